"""The pipe pair between the loop and its companion process: length-prefixed frames.

A frame is a 4-byte little-endian length and a body: a msgpack map with a ``kind``, or a
fixed binary layout whose first byte (below 0x80, where no msgpack map starts) is its tag
(``frames``, ``queued``); ``receive`` returns the map decoded and a binary body as bytes. Writes never
block: what the pipe cannot take now waits in a backlog that every later call flushes first,
so frames arrive whole and in order. Reads are non-blocking too and keep partial frames.
End of file on the read side means the peer has gone.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import struct
from collections import deque
from typing import Any

import msgpack

_HEADER = struct.Struct("<I")
MAX_FRAME_BYTES = 1 << 30
_READ_CHUNK = 1 << 16
_MSGPACK_MAP_MIN = 0x80
"""Every msgpack map starts at or above this byte (fixmap 0x80-0x8f, map16 0xde, map32 0xdf)."""


class LinkClosedError(Exception):
    """The peer closed its end (or died): no frame will come or go any more."""


class Link:
    """One end of the pair: ``send`` frames on ``write_fd``, ``receive`` them from ``read_fd``."""

    def __init__(self, read_fd: int, write_fd: int) -> None:
        os.set_blocking(read_fd, False)
        os.set_blocking(write_fd, False)
        self.read_fd = read_fd
        self.write_fd = write_fd
        self._inbuf = bytearray()
        self._backlog: deque[memoryview] = deque()
        self.peer_gone = False
        self.sent = 0
        self.received = 0

    @property
    def fd(self) -> int:
        """The descriptor to select() on for incoming frames."""
        return self.read_fd

    def send(self, kind: str, **fields: Any) -> None:
        """Queue one frame and write as much as the pipe takes now (never blocks)."""
        fields["kind"] = kind
        body: bytes = msgpack.packb(fields, use_bin_type=True)
        self.send_body(body)

    def send_body(self, body: bytes) -> None:
        """Queue one frame body already encoded (a binary frame) and write what the pipe takes now."""
        self._backlog.append(memoryview(_HEADER.pack(len(body)) + body))
        self.sent += 1
        self.flush()

    def flush(self) -> bool:
        """Write queued bytes until the pipe is full; True when nothing is left queued."""
        backlog = self._backlog
        while backlog:
            chunk = backlog[0]
            try:
                written = os.write(self.write_fd, chunk)
            except BlockingIOError:
                return False
            except (BrokenPipeError, OSError):
                self.peer_gone = True
                backlog.clear()
                return True
            if written == len(chunk):
                backlog.popleft()
            else:
                backlog[0] = chunk[written:]
        return True

    @property
    def pending_bytes(self) -> int:
        """Bytes queued but not yet written."""
        return sum(len(chunk) for chunk in self._backlog)

    def _fill(self) -> None:
        while True:
            try:
                data = os.read(self.read_fd, _READ_CHUNK)
            except BlockingIOError:
                return
            except OSError:
                self.peer_gone = True
                return
            if not data:
                self.peer_gone = True
                return
            self._inbuf += data
            if len(data) < _READ_CHUNK:
                return

    def _frame_ready(self) -> int:
        buf = self._inbuf
        if len(buf) < _HEADER.size:
            return -1
        (size,) = _HEADER.unpack_from(buf)
        if size > MAX_FRAME_BYTES:
            raise LinkClosedError(f"frame of {size} bytes on the link: the peer is not an lgpc process")
        return size if len(buf) >= _HEADER.size + size else -1

    def readable(self) -> bool:
        """True when a whole frame is waiting (reads what the pipe holds, without blocking)."""
        if self._frame_ready() >= 0:
            return True
        self._fill()
        return self._frame_ready() >= 0

    def wait_readable(self, timeout_ms: int) -> bool:
        """Block up to ``timeout_ms`` for a whole frame (the unpaced clock's idle wait)."""
        if self.readable():
            return True
        select.select([self.read_fd], [], [], timeout_ms / 1000)
        return self.readable()

    def receive(self) -> dict[str, Any] | bytes | None:
        """The next whole frame (a map, or a binary body as bytes), or None.

        Raises LinkClosedError once the peer is gone and drained.
        """
        if not self.readable():
            if self.peer_gone:
                raise LinkClosedError("the peer closed the link")
            return None
        size = self._frame_ready()
        start = _HEADER.size
        body = bytes(self._inbuf[start : start + size])
        del self._inbuf[: start + size]
        self.received += 1
        if body and body[0] < _MSGPACK_MAP_MIN:
            return body
        frame: dict[str, Any] = msgpack.unpackb(body, raw=False)
        return frame

    def close(self) -> None:
        """Flush what the pipe takes now, then close both descriptors."""
        self.flush()
        for fd in (self.read_fd, self.write_fd):
            with contextlib.suppress(OSError):
                os.close(fd)


_F_SETPIPE_SZ = 1031
_PIPE_BYTES = 1 << 20


def link_pair() -> tuple[tuple[int, int], tuple[int, int]]:
    """Two pipes (1 MiB buffers where allowed): ((loop_r, loop_w), (companion_r, companion_w))."""
    to_loop_r, to_loop_w = os.pipe()
    to_companion_r, to_companion_w = os.pipe()
    for fd in (to_loop_w, to_companion_w):
        with contextlib.suppress(OSError):
            fcntl.fcntl(fd, _F_SETPIPE_SZ, _PIPE_BYTES)
    return (to_loop_r, to_companion_w), (to_companion_r, to_loop_w)


__all__ = ["MAX_FRAME_BYTES", "Link", "LinkClosedError", "link_pair"]
