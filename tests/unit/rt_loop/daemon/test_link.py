"""The loop <-> companion link: whole frames in order, a backlog instead of blocking, EOF as an error."""

from __future__ import annotations

import os
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.law import LawSpec
from protocol.messages import Baseline, Evaluate
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.frames import is_window_done, pack_window_done, unpack_window_done
from rt_loop.daemon.jobs import baseline_job, evaluate_job
from rt_loop.daemon.link import Link, LinkClosedError, link_pair
from rt_loop.daemon.queued import is_enqueue, pack_enqueue, unpack_enqueue


def _pair() -> tuple[Link, Link]:
    (a_read, a_write), (b_read, b_write) = link_pair()
    return Link(a_read, a_write), Link(b_read, b_write)


def _drain(receiver: Link, sender: Link, want: int) -> list[Any]:
    """The next ``want`` frames (maps, or binary bodies as bytes)."""
    frames: list[Any] = []
    for _ in range(100_000):
        sender.flush()
        frame = receiver.receive()
        if frame is not None:
            frames.append(frame)
            if len(frames) == want:
                return frames
    raise AssertionError(f"only {len(frames)} of {want} frames arrived")


scalars = st.none() | st.booleans() | st.integers(-(2**63), 2**63 - 1) | st.text(max_size=20)
values = st.recursive(
    scalars | st.binary(max_size=64),
    lambda inner: st.lists(inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.dictionaries(st.text(min_size=1, max_size=8), values, max_size=5), min_size=1, max_size=8))
def test___frames___arrive_whole_and_in_order(bodies: list[dict[str, object]]) -> None:
    loop, companion = _pair()
    try:
        for body in bodies:
            loop.send("x", **{k: v for k, v in body.items() if k != "kind"})
        got = _drain(companion, loop, len(bodies))
        assert [{k: v for k, v in frame.items() if k != "kind"} for frame in got] == [
            {k: v for k, v in body.items() if k != "kind"} for body in bodies
        ]
        assert all(frame["kind"] == "x" for frame in got)
    finally:
        loop.close()
        companion.close()


def test___more_than_the_pipe_holds___is_kept_in_the_backlog_not_blocking() -> None:
    loop, companion = _pair()
    try:
        big = b"\x07" * (3 << 20)
        loop.send("big", payload=big)
        loop.send("after", n=1)
        assert loop.pending_bytes > 0, "a 3 MiB frame cannot fit a pipe at once"
        first, second = _drain(companion, loop, 2)
        assert first["payload"] == big and second == {"kind": "after", "n": 1}
        assert loop.pending_bytes == 0
    finally:
        loop.close()
        companion.close()


def test___peer_gone___frames_already_sent_still_arrive_then_link_closed() -> None:
    loop, companion = _pair()
    loop.send("last", n=7)
    loop.close()
    try:
        assert companion.receive() == {"kind": "last", "n": 7}
        with pytest.raises(LinkClosedError, match="closed"):
            companion.receive()
        companion.send("into the void", n=1)
        assert companion.peer_gone
    finally:
        companion.close()


def test___garbage_length___is_refused_as_not_an_lgpc_peer() -> None:
    read_fd, write_fd = os.pipe()
    other_read, other_write = os.pipe()
    link = Link(read_fd, other_write)
    try:
        os.write(write_fd, struct.pack("<I", 0xFFFFFFFF) + b"junk")
        with pytest.raises(LinkClosedError, match="not an lgpc process"):
            link.receive()
    finally:
        link.close()
        os.close(write_fd)
        os.close(other_read)


def test___jobs___survive_the_link_exactly(tmp_path: object) -> None:
    config = LoopConfig(min_baseline_window_s=0.05, window_s=0.5)
    law = LawSpec(instructions=[(0, 1, 0, 3), (3, 4, 2, 3)], constants=[0.25], inputs=["s'1", "s'2", "h7"])
    replay = np.array([[1, 0, 1, 0], [0, 1, 0, 1]] * 5, dtype=np.uint8)
    jobs = [
        evaluate_job(Evaluate(id=1, eval_id="law:a@1", law=law, record_trace=True), config, 2000),
        evaluate_job(Evaluate(id="r", eval_id="replay", replay=replay.tobytes()), config, 2000),
        baseline_job(Baseline(id=None, eval_id="b", window_s=0.05), config, 2000),
    ]
    loop, companion = _pair()
    try:
        for seq, job in enumerate(jobs, start=7):
            companion.send_body(pack_enqueue(seq, job))
            companion.send("lease", client_id=None)
        frames = _drain(loop, companion, 2 * len(jobs))
    finally:
        loop.close()
        companion.close()
    assert [f["kind"] for f in frames[1::2]] == ["lease"] * 3
    for seq, (job, frame) in enumerate(zip(jobs, frames[0::2], strict=True), start=7):
        assert isinstance(frame, bytes) and is_enqueue(frame)
        back = unpack_enqueue(frame)
        assert (back.seq, back.kind, back.eval_id) == (seq, job.kind, job.eval_id)
        assert (back.settle_ticks, back.window_ticks) == (job.settle_ticks, job.window_ticks)
        assert np.array_equal(back.law_i, job.compiled.law_i)
        assert back.law_f.tobytes() == job.compiled.law_f.tobytes()
        assert back.law_i.flags.writeable and back.law_i.dtype == np.int32
        assert (back.replay is None) == (job.replay is None)
        if job.replay is not None:
            assert back.replay is not None and np.array_equal(back.replay, job.replay)
        assert (back.started, back.window_missed, back.notes) == (False, 0, [])


def test___a_truncated_or_foreign_binary_frame___is_refused_with_its_size() -> None:
    config = LoopConfig(min_baseline_window_s=0.05)
    body = pack_enqueue(1, baseline_job(Baseline(id=None, eval_id="b", window_s=0.05), config, 2000))
    with pytest.raises(ValueError, match="does not match its lengths"):
        unpack_enqueue(body[:-1])
    with pytest.raises(ValueError, match="not an enqueue frame"):
        unpack_enqueue(b"\x02" + body[1:])
    with pytest.raises(ValueError, match="not a window_done frame"):
        unpack_window_done(body)


@settings(max_examples=60, deadline=None)
@given(
    seq=st.integers(0, 2**62),
    last_k=st.integers(-1, 2**62),
    counts=st.tuples(*(st.integers(0, 2**40) for _ in range(3)), st.integers(0, 2**62)),
    reals=st.tuples(st.floats(allow_nan=False), st.floats(allow_nan=False), st.floats(allow_nan=False)),
    eval_id=st.text(max_size=40),
    notes=st.lists(st.text(max_size=30), max_size=3),
    acc=st.tuples(st.binary(max_size=64), st.binary(max_size=64)),
)
def test___a_window_done_frame___carries_every_field_exactly(
    seq: int,
    last_k: int,
    counts: tuple[int, int, int, int],
    reals: tuple[float, float, float],
    eval_id: str,
    notes: list[str],
    acc: tuple[bytes, bytes],
) -> None:
    fields = {
        "seq": seq,
        "eval_id": eval_id,
        "last_k": last_k,
        "acc_f": acc[0],
        "acc_i": acc[1],
        "window_missed": counts[0],
        "late_samples": counts[1],
        "daq_errors": counts[2],
        "first_sample_index": counts[3],
        "rest_s": reals[0],
        "q_pa": reals[1],
        "started_unix": reals[2],
        "notes": notes,
    }
    body = pack_window_done(**fields)  # type: ignore[arg-type]
    assert is_window_done(body) and not is_enqueue(body)
    assert unpack_window_done(body) == {"kind": "window_done", **fields}
