"""The link protocol between the tick thread and its companion: the kinds of frame and what each carries.

Frames travel over ``rt_loop.daemon.link`` (length-prefixed msgpack maps with a ``kind``),
except the two that every evaluation sends, ``enqueue`` and ``window_done``: those have a
fixed binary layout (``rt_loop.daemon.queued`` and below), so the tick thread packs and
unpacks them with one ``struct`` call instead of building and reading maps. Per-tick samples
never travel as frames: they go through the shared-memory ring (``rt_loop.daemon.ring``).

Companion -> tick thread (at most one is applied per tick, in the slack after the write):

- ``enqueue``: an accepted job, binary (``queued.pack_enqueue``: seq, kind, phases, law, eval_id,
  replay);
- ``lease`` {client_id | None, reason}: the lease was taken, or lapsed (drop the queue);
- ``abort`` {token, eval_id | None} and ``reset`` {token}: answered with ``reply``;
- ``fault`` {reason}: the companion cannot store results (spool or trace unwritable): FAULT;
- ``stop`` {reason}: stop the loop (valves OFF) and exit.

Tick thread -> companion:

- ``ready`` {endpoint} / ``failed`` {message}: the companion's own start (companion -> loop);
- ``state`` {...}: a snapshot after every change (state, phase, jobs, FAULT reason, ops), with
  the ``transitions`` [from_state, to_state, reason, tick] since the last one (the companion logs them);
- ``window_done``: a job's window ended, binary (``pack_window_done``): its counters and the
  kernel's raw window accumulators (``outcome.stats_from_accumulators`` reads them);
  the companion builds the result from them and the window's samples in the ring;
- ``dropped`` {request_id, eval_id, code, message}: an accepted job dropped (FAULT, stopping);
- ``reply`` {token, ...}: the answer to ``abort`` / ``reset``;
- ``event`` {event, ...}: anything else worth a log line (lease changes seen by the loop).
"""

from __future__ import annotations

import struct
from enum import StrEnum
from typing import Any

import msgpack


class ToLoop(StrEnum):
    """Frames the companion sends the tick thread."""

    ENQUEUE = "enqueue"
    LEASE = "lease"
    ABORT = "abort"
    RESET = "reset"
    FAULT = "fault"
    STOP = "stop"


class ToCompanion(StrEnum):
    """Frames the tick thread (or the companion's own start-up) sends the companion side."""

    READY = "ready"
    FAILED = "failed"
    STATE = "state"
    WINDOW_DONE = "window_done"
    DROPPED = "dropped"
    REPLY = "reply"
    EVENT = "event"


WINDOW_DONE_TAG = 2
_WINDOW_HEAD = struct.Struct("<Bqqqqqqdddiiii")


def pack_window_done(
    *,
    seq: int,
    eval_id: str,
    last_k: int,
    acc_f: bytes,
    acc_i: bytes,
    window_missed: int,
    late_samples: int,
    daq_errors: int,
    rest_s: float,
    q_pa: float,
    started_unix: float,
    first_sample_index: int,
    notes: list[str],
) -> bytes:
    """The ``window_done`` frame body: fixed fields, then accumulators, eval_id and (msgpack) notes."""
    name = eval_id.encode()
    packed_notes = msgpack.packb(notes) if notes else b""
    head = _WINDOW_HEAD.pack(
        WINDOW_DONE_TAG,
        seq,
        last_k,
        window_missed,
        late_samples,
        daq_errors,
        first_sample_index,
        rest_s,
        q_pa,
        started_unix,
        len(acc_f),
        len(acc_i),
        len(name),
        len(packed_notes),
    )
    return b"".join((head, acc_f, acc_i, name, packed_notes))


def is_window_done(body: bytes) -> bool:
    """True for a ``window_done`` frame body (as opposed to a msgpack map)."""
    return len(body) >= _WINDOW_HEAD.size and body[0] == WINDOW_DONE_TAG


def unpack_window_done(body: bytes) -> dict[str, Any]:
    """The fields of a ``window_done`` body, as the map ``outcome.report_from_frame`` reads."""
    if not is_window_done(body):
        raise ValueError(f"not a window_done frame ({len(body)} bytes)")
    fields = _WINDOW_HEAD.unpack_from(body)
    n_f, n_i, n_name, n_notes = fields[10:]
    start = _WINDOW_HEAD.size
    if len(body) != start + n_f + n_i + n_name + n_notes:
        raise ValueError(f"window_done frame of {len(body)} bytes does not match its lengths")
    acc_f = body[start : start + n_f]
    start += n_f
    acc_i = body[start : start + n_i]
    start += n_i
    eval_id = body[start : start + n_name].decode()
    start += n_name
    notes = msgpack.unpackb(body[start:]) if n_notes else []
    return {
        "kind": ToCompanion.WINDOW_DONE.value,
        "seq": fields[1],
        "eval_id": eval_id,
        "last_k": fields[2],
        "acc_f": acc_f,
        "acc_i": acc_i,
        "window_missed": fields[3],
        "late_samples": fields[4],
        "daq_errors": fields[5],
        "first_sample_index": fields[6],
        "rest_s": fields[7],
        "q_pa": fields[8],
        "started_unix": fields[9],
        "notes": notes,
    }


__all__ = [
    "WINDOW_DONE_TAG",
    "ToCompanion",
    "ToLoop",
    "is_window_done",
    "pack_window_done",
    "unpack_window_done",
]
