"""A ``lgpc rig`` session with one loop: reach it, take and give back the lease, explain refusals.

Every failure becomes a RigError of one line that says what happened and what to do:
the loop unreachable, the lease held by a campaign, the loop in FAULT, a request refused.
Only results of this session's own evaluations are acknowledged; results the loop re-sends
for a campaign stay unacknowledged, so the campaign still gets them.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from learner.errors import LearnerError

if TYPE_CHECKING:
    from learner.client import LoopClient
    from protocol.messages import ResultMessage, Status, Welcome

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5560"
_ENDPOINT = re.compile(r"^(tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):\d{1,5}|ipc://.+)$")

_REFUSALS = {
    "no_trace": "the loop has no trace of that result (recorded without a trace, or pruned)",
    "lease_held": "another client holds the loop's lease",
    "no_lease": "this session lost the loop's lease",
    "fault": "the loop is in FAULT; fix the cause, then `lgpc rig reset`",
    "queue_full": "the loop's queue is full; wait for its evaluations or `lgpc rig abort`",
    "no_baseline": "the loop has no valid baseline; give --baseline to measure one first",
    "shutting_down": "the loop is stopping",
    "bad_state": "the loop is not in a state that allows this",
    "out_of_range": "a duration is beyond the loop's limits",
    "invalid_law": "the loop cannot compile this law",
    "input_unavailable": "the law reads a tap the rig does not offer for feedback",
    "invalid_replay": "the loop refused the command sequence",
}


class RigError(LearnerError):
    """A refusal or failure of a ``lgpc rig`` command, as one line."""


def rig_client_id() -> str:
    """This host's ``lgpc rig`` client id (a crashed session's lease is taken back at once)."""
    host = "".join(c for c in socket.gethostname() if c.isalnum() or c in "._-")[:40] or "host"
    return f"lgpc-rig@{host}"


@dataclass
class RigSession:
    """A connected client; ``welcome`` is set once the session holds the lease."""

    client: LoopClient
    endpoint: str
    welcome: Welcome | None = None

    def status(self) -> Status:
        """The loop's status (no lease needed)."""
        status: Status = call(self, self.client.status, "status")
        return status

    def wait_own_result(self, eval_id: str, timeout_s: float) -> ResultMessage:
        """This session's result of ``eval_id``, acknowledged; RigError if dropped or late."""
        from learner.client import LoopRejectedError, LoopTimeoutError

        try:
            message = self.client.wait_result(eval_id, timeout_s=timeout_s)
        except LoopRejectedError as exc:
            raise refusal(exc, f"the loop dropped {eval_id}") from None
        except LoopTimeoutError:
            raise RigError(
                f"no result for {eval_id} within {timeout_s:g} s from {self.endpoint}; "
                "`lgpc rig status` shows what the loop is doing"
            ) from None
        call(self, lambda: self.client.ack(message.result_id), "ack")
        return message


def refusal(exc: Any, what: str) -> RigError:
    """A RigError from a LoopRejectedError: what was refused, why, and the loop's own words."""
    code = exc.code.value
    reason = _REFUSALS.get(code, code)
    return RigError(f"{what}: {reason} ({code}: {exc.message})")


def call(session: RigSession, request: Any, what: str) -> Any:
    """Run one client request; timeouts and refusals become RigError."""
    from learner.client import LoopClientError, LoopRejectedError, LoopTimeoutError

    try:
        return request()
    except LoopRejectedError as exc:
        raise refusal(exc, f"{what} refused") from None
    except LoopTimeoutError:
        raise unreachable(session.endpoint, session.client.timeout_s) from None
    except LoopClientError as exc:
        raise RigError(f"{what}: {exc}") from None


def unreachable(endpoint: str, timeout_s: float) -> RigError:
    """The loop did not answer."""
    return RigError(
        f"no answer from {endpoint} within {timeout_s:g} s; is `lgpc loop` running there "
        "(systemctl status lgpc-loop), and is --loop its endpoint?"
    )


@contextmanager
def connect(
    endpoint: str,
    timeout_s: float,
    *,
    lease: bool,
    take_lease: bool = False,
    allow_fault: bool = False,
    server_key: bytes | None = None,
    client_keys: tuple[bytes, bytes] | None = None,
) -> Iterator[RigSession]:
    """A session with the loop at ``endpoint``; with ``lease``, holding it (given back on exit).

    Refused before taking the lease when another client holds it (unless ``take_lease``:
    then this session takes it over under the holder's id) or when the loop is in FAULT
    (unless ``allow_fault``, for ``reset``).
    """
    import zmq

    from learner.client import LoopClient, LoopClientError

    if not _ENDPOINT.match(endpoint):
        raise RigError(f"--loop {endpoint!r}: give a ZeroMQ address such as tcp://HOST:5560 or ipc:///PATH")
    client = LoopClient(
        rig_client_id(), timeout_s=timeout_s, curve_server_key=server_key, curve_client_keys=client_keys
    )
    client.connect(endpoint)
    session = RigSession(client, endpoint)
    try:
        if lease:
            status = session.status()
            holder = status.lease_holder
            if holder is not None and holder != client.client_id:
                if not take_lease:
                    raise RigError(
                        f"the loop's lease is held by {holder!r} (a campaign?); stop it, wait for its "
                        "lease to lapse, or give --take-lease to take it over"
                    )
                client.client_id = holder
            if status.state == "FAULT" and not allow_fault:
                raise RigError(
                    f"the loop is in FAULT ({status.fault_reason or 'no reason given'}); "
                    "fix the cause, then `lgpc rig reset`"
                )
            session.welcome = call(session, client.hello, "hello")
        yield session
    finally:
        if session.welcome is not None:
            with contextlib.suppress(LoopClientError, zmq.ZMQError):
                client.bye()  # the loop may be gone; the lease then lapses by itself
        client.close()


def endpoint_default() -> str:
    """``$LGPC_LOOP_ENDPOINT``, else the loop's default endpoint."""
    return os.environ.get("LGPC_LOOP_ENDPOINT", DEFAULT_ENDPOINT)
