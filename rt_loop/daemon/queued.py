"""The tick thread's view of a job, and the fixed binary ``enqueue`` frame that carries it.

The companion builds the full ``jobs.Job`` (law, hash, trace settings, request id); the tick
thread needs only what it runs and counts, so the frame carries just that, in one fixed
layout the loop reads with one ``struct`` call and two array copies (a msgpack map and two
dataclasses cost it several times more on cold caches, right after a tick).

Layout (little-endian): tag ``ENQUEUE_TAG`` (u8), kind (u8: ``JOB_KINDS``), seq (i64),
settle_ticks (i64), window_ticks (i64), then the byte lengths (u32) of law_i (int32),
law_f (float64), eval_id (UTF-8) and replay (N x 4 uint8, 0 bytes: none), then those bytes.
A msgpack map never starts with a byte below 0x80, so the tag tells the two kinds apart.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rt_loop.daemon.jobs import Job
from rt_loop.law.layout import NL

ENQUEUE_TAG = 1
JOB_KINDS = ("law", "baseline", "replay")
_HEAD = struct.Struct("<BBqqqIIII")


@dataclass(slots=True)
class QueuedJob:
    """A job as the tick thread runs it: its law or replay, its phases, and what it counts meanwhile."""

    seq: int
    kind: str
    eval_id: str
    law_i: NDArray[np.int32]
    law_f: NDArray[np.float64]
    settle_ticks: int
    window_ticks: int
    replay: NDArray[np.uint8] | None = None
    started: bool = False
    rest_s: float = 0.0
    started_unix: float = 0.0
    first_sample_index: int = 0
    late_samples_start: int = 0
    window_missed: int = 0
    late_samples: int = 0
    daq_errors: int = 0
    q_pa: float = 0.0
    notes: list[str] = field(default_factory=list)


def pack_enqueue(seq: int, job: Job) -> bytes:
    """The ``enqueue`` frame body of an accepted job (companion side)."""
    law_i = job.compiled.law_i.tobytes()
    law_f = job.compiled.law_f.tobytes()
    eval_id = job.eval_id.encode()
    replay = b"" if job.replay is None else job.replay.tobytes()
    head = _HEAD.pack(
        ENQUEUE_TAG,
        JOB_KINDS.index(job.kind),
        seq,
        job.settle_ticks,
        job.window_ticks,
        len(law_i),
        len(law_f),
        len(eval_id),
        len(replay),
    )
    return b"".join((head, law_i, law_f, eval_id, replay))


def is_enqueue(body: bytes | bytearray | memoryview) -> bool:
    """True for an ``enqueue`` frame body (as opposed to a msgpack map)."""
    return len(body) >= _HEAD.size and body[0] == ENQUEUE_TAG


def unpack_enqueue(body: bytes) -> QueuedJob:
    """The QueuedJob of an ``enqueue`` frame body (arrays copied out of it); ValueError if malformed."""
    if not is_enqueue(body):
        raise ValueError(f"not an enqueue frame ({len(body)} bytes)")
    _, kind, seq, settle, window, n_i, n_f, n_id, n_replay = _HEAD.unpack_from(body)
    start = _HEAD.size
    if len(body) != start + n_i + n_f + n_id + n_replay or n_i % 4 or n_f % 8 or n_replay % NL:
        raise ValueError(f"enqueue frame of {len(body)} bytes does not match its lengths")
    law_i = np.frombuffer(body, np.int32, n_i // 4, start).copy()
    start += n_i
    law_f = np.frombuffer(body, np.float64, n_f // 8, start).copy()
    start += n_f
    eval_id = body[start : start + n_id].decode()
    start += n_id
    replay = np.frombuffer(body, np.uint8, n_replay, start).reshape(-1, NL).copy() if n_replay else None
    return QueuedJob(seq, JOB_KINDS[kind], eval_id, law_i, law_f, settle, window, replay)


__all__ = ["ENQUEUE_TAG", "JOB_KINDS", "QueuedJob", "is_enqueue", "pack_enqueue", "unpack_enqueue"]
