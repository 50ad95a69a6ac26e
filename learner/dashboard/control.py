"""Control actions (abort, reset) from the page: take the lease, act, give it back.

Both need the loop's lease (docs/protocol.md), so they only work while no learner holds
it (e.g. after a campaign died and left the loop in FAULT); otherwise the loop refuses
with ``lease_held`` and the page says so. Only with ``--allow-control``.
"""

from __future__ import annotations

from dataclasses import dataclass

from learner.client import LoopClient, LoopClientError, LoopRejectedError

ACTIONS = ("abort", "reset")
CLIENT_ID = "lgpc-dashboard"


@dataclass(frozen=True)
class ControlOutcome:
    """What the loop said, in one sentence."""

    ok: bool
    message: str


def act(endpoint: str, action: str, timeout_s: float = 5.0) -> ControlOutcome:
    """``hello``, then ``abort`` (everything queued or running) or ``reset`` (leave FAULT), then ``bye``."""
    if action not in ACTIONS:
        return ControlOutcome(False, f"unknown action {action!r}; use one of {', '.join(ACTIONS)}")
    client = LoopClient(CLIENT_ID, timeout_s=timeout_s, heartbeat=False)
    try:
        client.connect(endpoint)
        client.hello()
        try:
            if action == "abort":
                aborted = client.abort(None)
                message = f"aborted {', '.join(aborted)}" if aborted else "nothing to abort"
            else:
                client.reset()
                message = "reset: the loop left FAULT for IDLE (valves OFF)"
        finally:
            client.bye()
        return ControlOutcome(True, message)
    except LoopRejectedError as exc:
        return ControlOutcome(False, f"{action} refused by {endpoint}: {exc}")
    except LoopClientError as exc:
        return ControlOutcome(False, f"{action} on {endpoint} failed: {exc}")
    finally:
        client.close()
