"""A store file a start left without tables (killed between creating it and its schema) is a new store."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from learner.errors import StoreError
from learner.store import CampaignStore, holds_campaign


def _empty_wal_file(path: Path) -> None:
    db = sqlite3.connect(path)
    db.execute("PRAGMA journal_mode=WAL")
    db.close()


def test___sqlite_file_without_tables___holds_no_campaign_and_opens_as_a_new_store(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    _empty_wal_file(path)
    assert not holds_campaign(path)
    store = CampaignStore(path)
    try:
        assert store.meta() == {}
    finally:
        store.close()
    assert holds_campaign(path)


def test___sqlite_file_without_tables___read_only_open_says_it_is_empty(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    _empty_wal_file(path)
    size = path.stat().st_size
    with pytest.raises(StoreError, match="is empty"):
        CampaignStore(path, create=False)
    assert path.stat().st_size == size


def test___missing_or_zero_byte_file___holds_no_campaign(tmp_path: Path) -> None:
    assert not holds_campaign(tmp_path / "absent.sqlite")
    (tmp_path / "zero.sqlite").touch()
    assert not holds_campaign(tmp_path / "zero.sqlite")
