"""Trace retention: the oldest HDF5 traces go past an age or a size; fresh ones never."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from learner.cli import main
from learner.errors import ConfigError
from learner.trace_retention import GIB, prune_traces

NOW = 2_000_000_000.0
DAY = 86400.0


def _trace(folder: Path, name: str, age_s: float, size: int = 1000) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)
    os.utime(path, (NOW - age_s, NOW - age_s))
    return path


def test___max_age___deletes_only_older_traces(tmp_path: Path) -> None:
    old = _trace(tmp_path, "a/old.h5", 40 * DAY)
    young = _trace(tmp_path, "b/young.h5", 2 * DAY)
    other = _trace(tmp_path, "notes.txt", 400 * DAY)
    report = prune_traces(tmp_path, max_age_days=30, now=NOW)
    assert report.deleted == [old] and not old.exists() and young.exists() and other.exists()
    assert report.kept == 1 and report.freed_bytes == 1000


def test___max_size___deletes_the_oldest_first_and_spares_fresh_files(tmp_path: Path) -> None:
    files = [_trace(tmp_path, f"t{i}.h5", age, 400) for i, age in enumerate((300.0, 200.0, 100.0, 10.0))]
    report = prune_traces(tmp_path, max_gib=900 / GIB, now=NOW)
    assert report.deleted == files[:2] and report.kept_bytes == 800
    report = prune_traces(tmp_path, max_gib=0, now=NOW)
    assert report.deleted == [files[2]] and files[3].exists(), "a file written in the last minute stays"


def test___dry_run___deletes_nothing(tmp_path: Path) -> None:
    old = _trace(tmp_path, "old.h5", 40 * DAY)
    assert prune_traces(tmp_path, max_age_days=1, dry_run=True, now=NOW).deleted == [old] and old.exists()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({}, "give --max-age-days, --max-gib or both"), ({"max_age_days": 0}, "must be positive")],
)
def test___bad_settings___clear_errors(tmp_path: Path, kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        prune_traces(tmp_path, **kwargs)


def test___cli___says_what_went_and_missing_folder_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _trace(tmp_path, "old.h5", 40 * DAY)
    os.utime(tmp_path / "old.h5", (1.0, 1.0))
    assert main(["traces", "prune", str(tmp_path), "--max-age-days", "30"]) == 0
    assert "deleted 1 traces" in capsys.readouterr().out
    assert main(["traces", "prune", str(tmp_path / "none"), "--max-gib", "1"]) == 2
    err = capsys.readouterr().err
    assert "lgpc traces prune: error: trace folder" in err and len(err.strip().splitlines()) == 1
