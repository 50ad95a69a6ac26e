"""Serve recorded HDF5 traces in chunks (the ``trace`` request), so a remote client need not share a disk.

Only files directly in the loop's ``trace_dir`` named ``<eval_id>-<result_id>.h5`` are served;
result ids cannot hold a path separator or a glob character (``protocol.messages.Name``), and a
file that resolves outside ``trace_dir`` (a symbolic link) is refused. The CRC-32 of a whole
file is computed once per (size, mtime) and kept.
"""

from __future__ import annotations

import zlib
from pathlib import Path

from protocol.errors import ErrorCode, ProtocolError
from protocol.messages import RequestId, TraceChunk

_CRC_BLOCK = 1 << 20


class TraceFiles:
    """The traces of one ``trace_dir``: find one by result id, read a chunk, its file's CRC-32."""

    def __init__(self, trace_dir: Path) -> None:
        self.trace_dir = trace_dir
        self._crc: dict[Path, tuple[int, int, int]] = {}

    def find(self, result_id: str) -> Path:
        """The trace file of ``result_id``; ProtocolError ``no_trace`` when there is none."""
        root = self.trace_dir.resolve()
        for path in sorted(self.trace_dir.glob(f"*-{result_id}.h5")):
            if path.is_file() and path.resolve().parent == root:
                return path
        raise ProtocolError(
            ErrorCode.NO_TRACE,
            f"no trace of result {result_id} in the loop's trace_dir (not recorded: ask with "
            "record_trace true; or pruned)",
        )

    def chunk(self, result_id: str, offset: int, max_bytes: int, request_id: RequestId = None) -> TraceChunk:
        """Up to ``max_bytes`` of the trace from ``offset`` (empty at or past its end) with the file's CRC."""
        path = self.find(result_id)
        with path.open("rb") as handle:
            stat = path.stat()
            crc = self._file_crc(path, stat.st_size, stat.st_mtime_ns)
            handle.seek(offset)
            data = handle.read(max_bytes) if offset < stat.st_size else b""
        return TraceChunk(
            id=request_id,
            result_id=result_id,
            offset=offset,
            data=data,
            total_bytes=stat.st_size,
            crc32=crc,
        )

    def _file_crc(self, path: Path, size: int, mtime_ns: int) -> int:
        known = self._crc.get(path)
        if known is not None and known[:2] == (size, mtime_ns):
            return known[2]
        crc = 0
        with path.open("rb") as handle:
            while block := handle.read(_CRC_BLOCK):
                crc = zlib.crc32(block, crc)
        self._crc[path] = (size, mtime_ns, crc)
        return crc


__all__ = ["TraceFiles"]
