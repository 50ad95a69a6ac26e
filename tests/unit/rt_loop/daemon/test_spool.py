"""The result spool: durable, ordered, idempotent acks, survives a restart."""

from __future__ import annotations

from pathlib import Path

import pytest

from rt_loop.daemon.spool import Spool


def test___put___stores_in_order_and_ack_removes(tmp_path: Path) -> None:
    spool = Spool(tmp_path)
    for n in range(3):
        spool.put(f"r{n}", bytes([n]) * 10)
    assert spool.ids() == ["r0", "r1", "r2"] and len(spool) == 3 and "r1" in spool
    assert spool.get("r1") == b"\x01" * 10
    assert spool.ack("r1") and not spool.ack("r1")
    assert [rid for rid, _ in spool.pending()] == ["r0", "r2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0000000000.r0.msgpack", "0000000002.r2.msgpack"]


def test___restart___finds_pending_results_and_continues_the_sequence(tmp_path: Path) -> None:
    first = Spool(tmp_path)
    first.put("a", b"A")
    first.put("b", b"B")
    first.ack("a")
    (tmp_path / ".tmp-c").write_bytes(b"half written")
    (tmp_path / "notes.txt").write_text("ignored")
    second = Spool(tmp_path)
    assert second.pending() == [("b", b"B")]
    assert not (tmp_path / ".tmp-c").exists()
    second.put("c", b"C")
    assert Spool(tmp_path).ids() == ["b", "c"]


def test___duplicate_or_unusable_ids___are_refused(tmp_path: Path) -> None:
    spool = Spool(tmp_path)
    spool.put("x", b"1")
    with pytest.raises(ValueError, match="already spooled"):
        spool.put("x", b"2")
    with pytest.raises(ValueError, match="cannot name a spool file"):
        spool.put("../escape", b"3")


def test___quarantine___moves_a_result_aside(tmp_path: Path) -> None:
    spool = Spool(tmp_path)
    spool.put("bad", b"?")
    moved = spool.quarantine("bad")
    assert moved is not None and moved.parent.name == "bad" and moved.read_bytes() == b"?"
    assert len(spool) == 0 and Spool(tmp_path).ids() == []
    assert spool.quarantine("missing") is None
