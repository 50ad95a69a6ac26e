"""A store file a start left without tables (killed between creating it and its schema) is a new store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from learner.errors import StoreError
from learner.store import CampaignStore, stored_meta


def _empty_wal_file(path: Path) -> None:
    db = sqlite3.connect(path)
    db.execute("PRAGMA journal_mode=WAL")
    db.close()


def test___sqlite_file_without_tables___has_no_meta_and_opens_as_a_new_store(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    _empty_wal_file(path)
    assert stored_meta(path) == {}
    store = CampaignStore(path)
    try:
        store.initialise({"preset": "SIMFF"})
    finally:
        store.close()
    assert stored_meta(path)["preset"] == "SIMFF"


def test___sqlite_file_without_tables___read_only_open_refuses_it_unchanged(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    _empty_wal_file(path)
    size = path.stat().st_size
    with pytest.raises(StoreError, match="not a campaign store"):
        CampaignStore(path, create=False)
    assert path.stat().st_size == size


def test___missing_or_zero_byte_file___has_no_stored_meta(tmp_path: Path) -> None:
    assert stored_meta(tmp_path / "absent.sqlite") == {}
    (tmp_path / "zero.sqlite").touch()
    assert stored_meta(tmp_path / "zero.sqlite") == {}
