"""The link protocol between the tick thread and its companion: the kinds of frame and what each carries.

Frames travel over ``rt_loop.daemon.link`` (length-prefixed msgpack maps with a ``kind``).
Per-tick samples never do: they go through the shared-memory ring (``rt_loop.daemon.ring``).

Companion -> tick thread (at most one is applied per tick, in the slack after the write):

- ``enqueue`` {seq, job}: an accepted job, packed (``jobs.job_to_frame``);
- ``lease`` {client_id | None, reason}: the lease was taken, or lapsed (drop the queue);
- ``abort`` {token, eval_id | None} and ``reset`` {token}: answered with ``reply``;
- ``fault`` {reason}: the companion cannot store results (spool or trace unwritable): FAULT;
- ``stop`` {reason}: stop the loop (valves OFF) and exit.

Tick thread -> companion:

- ``ready`` {endpoint} / ``failed`` {message}: the companion's own start (companion -> loop);
- ``state`` {...}: a snapshot after every change (state, phase, jobs, FAULT reason, ops);
- ``transition`` {from_state, to_state, reason, tick}: logged by the companion;
- ``window_done`` {seq, ...}: a job's window ended; its counters and the kernel's raw window
  accumulators (bytes: ``outcome.stats_from_accumulators``);
  the companion builds the result from them and the window's samples in the ring;
- ``dropped`` {request_id, eval_id, code, message}: an accepted job dropped (FAULT, stopping);
- ``reply`` {token, ...}: the answer to ``abort`` / ``reset``;
- ``event`` {event, ...}: anything else worth a log line (lease changes seen by the loop).
"""

from __future__ import annotations

from enum import StrEnum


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
    TRANSITION = "transition"
    WINDOW_DONE = "window_done"
    DROPPED = "dropped"
    REPLY = "reply"
    EVENT = "event"


__all__ = ["ToCompanion", "ToLoop"]
