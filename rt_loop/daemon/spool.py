"""Results on disk before they are sent, kept until the client acknowledges them.

One file per result, ``<seq>.<result_id>.msgpack``, written atomically (temporary file,
fsync, rename, fsync of the directory), so a crash leaves either the whole result or
nothing. A loop that restarts finds its unacknowledged results and sends them again.
"""

from __future__ import annotations

import os
import re
from pathlib import Path


class StorageError(RuntimeError):
    """A directory the loop must write to cannot be written: the message names it and what to do."""


def check_writable(directory: Path, what: str, flag: str) -> None:
    """Create ``directory`` if needed and write, fsync and delete a probe file in it; StorageError if not."""
    directory = Path(directory)
    probe = directory / f".probe-{os.getpid()}"
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as handle:
            handle.write(b"lgpc")
            handle.flush()
            os.fsync(handle.fileno())
        probe.unlink()
    except OSError as exc:
        raise StorageError(
            f"the {what} {directory} is not writable ({exc.strerror or exc}); fix its permissions or free "
            f"space, or give another directory with {flag}"
        ) from None


_NAME = re.compile(r"^(\d{10})\.([A-Za-z0-9_.:@+-]{1,64})\.msgpack$")


class Spool:
    """Unacknowledged results by id, oldest first, mirrored in memory for resending."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._entries: dict[str, tuple[Path, bytes]] = {}
        self._next_seq = 0
        for path in sorted(self.directory.iterdir()):
            match = _NAME.match(path.name)
            if match is None:
                if path.name.startswith(".tmp-"):
                    path.unlink(missing_ok=True)
                continue
            self._entries[match.group(2)] = (path, path.read_bytes())
            self._next_seq = max(self._next_seq, int(match.group(1)) + 1)

    def put(self, result_id: str, payload: bytes) -> Path:
        """Store ``payload`` durably under ``result_id`` (replacing nothing: ids are unique)."""
        if result_id in self._entries:
            raise ValueError(f"result {result_id} is already spooled")
        if not _NAME.match(f"{0:010d}.{result_id}.msgpack"):
            raise ValueError(f"result id {result_id!r} cannot name a spool file")
        path = self.directory / f"{self._next_seq:010d}.{result_id}.msgpack"
        tmp = self.directory / f".tmp-{result_id}"
        with open(tmp, "wb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        self._fsync_directory()
        self._next_seq += 1
        self._entries[result_id] = (path, payload)
        return path

    def ack(self, result_id: str) -> bool:
        """Forget an acknowledged result; False when it was not pending (acks are idempotent)."""
        entry = self._entries.pop(result_id, None)
        if entry is None:
            return False
        entry[0].unlink(missing_ok=True)
        return True

    def adopt(self, result_id: str, path: Path) -> bytes | None:
        """Take in a result another process spooled at ``path`` (the companion's view); None if gone."""
        try:
            payload = path.read_bytes()
        except FileNotFoundError:
            return None
        self._entries[result_id] = (path, payload)
        return payload

    def forget(self, result_id: str) -> bool:
        """Drop a result from memory without touching its file (the process that owns it deletes it)."""
        return self._entries.pop(result_id, None) is not None

    def quarantine(self, result_id: str) -> Path | None:
        """Move an unreadable result aside (``bad/``) so it is neither sent nor lost."""
        entry = self._entries.pop(result_id, None)
        if entry is None:
            return None
        bad = self.directory / "bad"
        bad.mkdir(exist_ok=True)
        target = bad / entry[0].name
        os.replace(entry[0], target)
        return target

    def get(self, result_id: str) -> bytes | None:
        """The stored payload of a pending result, or None."""
        entry = self._entries.get(result_id)
        return None if entry is None else entry[1]

    def pending(self) -> list[tuple[str, bytes]]:
        """(result_id, payload) of every unacknowledged result, oldest first."""
        return [(rid, payload) for rid, (_, payload) in self._entries.items()]

    def ids(self) -> list[str]:
        """Ids of the unacknowledged results, oldest first."""
        return list(self._entries)

    def __contains__(self, result_id: object) -> bool:
        return result_id in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def _fsync_directory(self) -> None:
        fd = os.open(self.directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


__all__ = ["Spool", "StorageError", "check_writable"]
