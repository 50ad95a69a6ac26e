"""Trace retention: delete the loop's oldest HDF5 traces past an age or a total size.

The loop writes one ``*.h5`` per evaluation with ``record_trace`` into its ``trace_dir``
and never deletes them; ``lgpc traces prune`` (daily, from ``lgpc-traces-prune.timer``)
keeps that folder within ``--max-age-days`` and ``--max-gib``. Files modified in the last
``min_age_s`` are never touched (the loop may be writing them). A result's ``trace_ref``
to a pruned file then names a file that is gone; the store's own short traces stay.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from learner.errors import ConfigError

GIB = 1024**3


@dataclass
class PruneReport:
    """What a prune deleted (or would delete, with ``dry_run``) and what it kept."""

    deleted: list[Path] = field(default_factory=list)
    freed_bytes: int = 0
    kept: int = 0
    kept_bytes: int = 0


def prune_traces(
    folder: str | Path,
    max_age_days: float | None = None,
    max_gib: float | None = None,
    *,
    dry_run: bool = False,
    now: float | None = None,
    min_age_s: float = 60.0,
) -> PruneReport:
    """Delete traces older than ``max_age_days``, then the oldest until the rest fit ``max_gib``."""
    root = Path(folder)
    if max_age_days is None and max_gib is None:
        raise ConfigError("give --max-age-days, --max-gib or both")
    if (max_age_days is not None and not max_age_days > 0) or (max_gib is not None and not max_gib >= 0):
        raise ConfigError("--max-age-days must be positive and --max-gib zero or more")
    if not root.is_dir():
        raise ConfigError(f"trace folder {str(root)!r} does not exist; give the loop's trace_dir")
    clock = time.time() if now is None else now
    files = []
    for path in root.rglob("*.h5"):
        try:
            stat = path.stat()
        except OSError:
            continue
        files.append((stat.st_mtime, stat.st_size, path))
    files.sort()
    report = PruneReport()
    keep = []
    for mtime, size, path in files:
        young = clock - mtime < min_age_s
        old = max_age_days is not None and clock - mtime > max_age_days * 86400.0
        if old and not young:
            _delete(path, size, report, dry_run)
        else:
            keep.append((mtime, size, path))
    if max_gib is not None:
        total = sum(size for _, size, _ in keep)
        limit = max_gib * GIB
        remaining = []
        for mtime, size, path in keep:
            if total > limit and clock - mtime >= min_age_s:
                _delete(path, size, report, dry_run)
                total -= size
            else:
                remaining.append((mtime, size, path))
        keep = remaining
    report.kept = len(keep)
    report.kept_bytes = sum(size for _, size, _ in keep)
    return report


def _delete(path: Path, size: int, report: PruneReport, dry_run: bool) -> None:
    if not dry_run:
        try:
            path.unlink()
        except FileNotFoundError:
            return
        except OSError as exc:
            raise ConfigError(f"cannot delete trace {str(path)!r}: {exc.strerror}") from None
    report.deleted.append(path)
    report.freed_bytes += size
