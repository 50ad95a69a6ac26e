"""The companion serves recorded traces in chunks (`trace`); `LoopClient.fetch_trace` assembles them."""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from pathlib import Path

import msgpack
import numpy as np
import pytest

from learner.client import LoopClient, LoopRejectedError
from protocol.errors import ErrorCode
from protocol.messages import Rejected, TraceChunk, TraceRequest
from tests.unit.rt_loop.daemon.test_companion import Harness


@pytest.fixture
def harness(tmp_path: Path) -> Iterator[Harness]:
    h = Harness(tmp_path, max_message_bytes=65536)
    (tmp_path / "traces").mkdir(exist_ok=True)
    yield h
    h.close()


def _trace(tmp_path: Path, name: str, size: int) -> bytes:
    data = np.random.default_rng(7).bytes(size)
    (tmp_path / "traces" / name).write_bytes(data)
    return data


def test___chunks___assemble_to_the_file_with_its_crc(harness: Harness, tmp_path: Path) -> None:
    data = _trace(tmp_path, "e1-r1.h5", 150_000)
    got, offset = b"", 0
    while True:
        chunk = harness.ask(TraceRequest(id=offset, result_id="r1", offset=offset, max_bytes=40_000))
        assert isinstance(chunk, TraceChunk) and chunk.id == offset and chunk.offset == offset
        assert chunk.total_bytes == len(data) and chunk.crc32 == zlib.crc32(data)
        if not chunk.data:
            break
        assert len(chunk.data) <= 40_000
        got += chunk.data
        offset += len(chunk.data)
    assert got == data


def test___max_bytes_above_the_message_limit___is_capped(harness: Harness, tmp_path: Path) -> None:
    _trace(tmp_path, "e1-r1.h5", 100_000)
    chunk = harness.ask(TraceRequest(id=1, result_id="r1", max_bytes=1 << 24))
    assert isinstance(chunk, TraceChunk) and len(chunk.data) == 65536


def test___unknown_result___is_rejected_no_trace(harness: Harness) -> None:
    reply = harness.ask(TraceRequest(id=1, result_id="nothing"))
    assert isinstance(reply, Rejected) and reply.code is ErrorCode.NO_TRACE
    assert "no trace of result nothing" in reply.message


def test___files_outside_trace_dir___are_never_served(harness: Harness, tmp_path: Path) -> None:
    (tmp_path / "e1-secret.h5").write_bytes(b"outside")
    (tmp_path / "traces" / "e1-linked.h5").symlink_to(tmp_path / "e1-secret.h5")
    for result_id in ("secret", "linked"):
        reply = harness.ask(TraceRequest(id=1, result_id=result_id))
        assert isinstance(reply, Rejected) and reply.code is ErrorCode.NO_TRACE
    for field, bad in (("result_id", "../e1-secret"), ("offset", -1)):
        request = {"v": 1, "type": "trace", "id": 2, "result_id": "secret", field: bad}
        harness.client.send(msgpack.packb(request))
        assert harness.client.poll(5000)
        raw = msgpack.unpackb(harness.client.recv())
        assert raw["type"] == "error" and raw["code"] == "invalid_message" and field in raw["message"]


def test___fetch_trace___copies_the_file_and_checks_it(harness: Harness, tmp_path: Path) -> None:
    data = _trace(tmp_path, "e2-r2.h5", 200_001)
    client = LoopClient(heartbeat=False, timeout_s=5.0)
    client.connect(harness.endpoint)
    try:
        dest = client.fetch_trace("r2", tmp_path / "copy.h5", chunk_bytes=30_000)
        assert dest.read_bytes() == data
        with pytest.raises(LoopRejectedError) as caught:
            client.fetch_trace("r404", tmp_path / "none.h5")
        assert caught.value.code is ErrorCode.NO_TRACE
        assert not (tmp_path / "none.h5").exists() and not (tmp_path / "none.h5.part").exists()
    finally:
        client.close()


def test___empty_file_and_offset_past_end___give_empty_chunks(harness: Harness, tmp_path: Path) -> None:
    _trace(tmp_path, "e3-r3.h5", 10)
    chunk = harness.ask(TraceRequest(id=1, result_id="r3", offset=99))
    assert isinstance(chunk, TraceChunk) and chunk.data == b"" and chunk.total_bytes == 10
    (tmp_path / "traces" / "e4-r4.h5").write_bytes(b"")
    client = LoopClient(heartbeat=False, timeout_s=5.0)
    client.connect(harness.endpoint)
    try:
        assert client.fetch_trace("r4", tmp_path / "empty.h5").read_bytes() == b""
    finally:
        client.close()
