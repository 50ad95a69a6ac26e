"""Fake DAQs and helpers for driving a LoopDaemon in-process: its companion pumped here, no socket."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from hw_drivers.base import DaqReadError, DaqWriteError
from protocol import codec
from protocol.law import LawSpec
from protocol.messages import Baseline, Evaluate, Hello, ResultMessage
from protocol.rig import RigConfig
from rt_loop.daemon.companion import Companion
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.loop import LoopDaemon
from rt_loop.daemon.spawn import ManualCompanion

RIG = RigConfig.model_validate({})
Q_PA = 137.8
CP_OFF = -0.2
CP_ON = -0.1
"""The fake plant: base Cp -0.2 with valves OFF, -0.1 with all lines ON (so J = 0.5 at 100 % duty)."""

ALWAYS_ON = LawSpec(instructions=[(2, 2, 0, 1)], constants=[0.5], inputs=["h1"])
"""output = 0.5 + 0.5 > 0: every line ON (after the one-sample latch)."""


def volts_for(cp: float) -> float:
    """The sensor voltage of Cp ``cp`` under the default rig calibration."""
    return RIG.volts_for_cp(cp, 0, Q_PA)


class RecordingDaq:
    """A DaqBackend whose Cp follows the latched lines; records every write with the loop's state."""

    hardware_timed = False

    def __init__(self, n_analog: int = 16) -> None:
        self.n_analog = n_analog
        self.late_samples = 0
        self.latch = np.zeros(4, dtype=np.uint8)
        self.writes: list[tuple[str, tuple[int, ...]]] = []
        self.reads = 0
        self.safe_states = 0
        self.started = False
        self.closed = False
        self.state_of: Callable[[], str] = lambda: "?"
        self.read_fails: Callable[[int], bool] = lambda n: False
        self.write_fails: Callable[[int], bool] = lambda n: False
        self.override: Callable[[int, NDArray[np.float64]], None] | None = None
        self.calls: list[str] = []

    def start(self) -> None:
        self.started = True
        self.calls.append("start")

    def read_into(self, volts: NDArray[np.float64]) -> int:
        self.reads += 1
        if self.read_fails(self.reads):
            raise DaqReadError("injected read failure", 0)
        cp = CP_OFF + (CP_ON - CP_OFF) * float(self.latch.mean())
        volts[:16] = volts_for(cp)
        if self.override is not None:
            self.override(self.reads, volts)
        return 1

    def write(self, lines: NDArray[np.uint8]) -> None:
        if self.write_fails(len(self.writes) + 1):
            self.writes.append((self.state_of(), (-1, -1, -1, -1)))
            raise DaqWriteError("injected write failure")
        self.latch[:] = lines
        self.writes.append((self.state_of(), tuple(int(v) for v in lines)))

    def safe_state(self) -> None:
        self.safe_states += 1
        self.latch[:] = 0
        self.calls.append("safe_state")

    def close(self) -> None:
        self.closed = True
        self.latch[:] = 0
        self.calls.append("close")


def loop_config(tmp_path: Path, **overrides: Any) -> LoopConfig:
    """A fast unpaced configuration: no rest, 10 ms settle, 50 ms windows and baselines."""
    values: dict[str, Any] = {
        "paced": False,
        "realtime": False,
        "rest_s": 0.0,
        "settle_s": 0.01,
        "window_s": 0.05,
        "min_baseline_window_s": 0.05,
        "spool_dir": tmp_path / "spool",
        "trace_dir": tmp_path / "traces",
    }
    values.update(overrides)
    return LoopConfig(**values)


class InProcessLoop:
    """A started LoopDaemon and its companion in this thread: ``run`` ticks, then pumps the companion.

    Requests go to the companion's handler table (``handle_payload``); what it would send
    collects in ``outbox``. Attributes not defined here are the tick thread's (``state``, ``phase``, ...).
    """

    def __init__(self, daemon: LoopDaemon) -> None:
        self.daemon = daemon
        handle = daemon.companion
        assert isinstance(handle, ManualCompanion)
        self.handle = handle
        self.companion: Companion = handle.companion

    def __getattr__(self, name: str) -> Any:
        return getattr(self.daemon, name)

    @property
    def outbox(self) -> list[tuple[bytes, BaseModel | bytes]]:
        """What the companion sent, in order."""
        return self.companion.outbox

    @property
    def spool(self) -> Any:
        """The companion's spool."""
        return self.companion.spool

    def pump(self) -> None:
        """Let the companion take the tick thread's frames and samples."""
        self.handle.pump()

    def run(self, max_ticks: int | None = None) -> None:
        """Tick (at most ``max_ticks``), then pump the companion."""
        self.daemon.run(max_ticks)
        self.pump()

    def handle_payload(self, identity: bytes, payload: bytes) -> str:
        """One request to the companion; abort and reset wait for the tick thread's answer."""
        kind = self.companion.handle_payload(identity, payload)
        for _ in range(10_000):
            if not self.companion._awaiting:
                break
            self.daemon.run(max_ticks=1)
            self.pump()
        return kind

    def status(self) -> Any:
        """The companion's ``status`` reply."""
        self.pump()
        return self.companion.status()

    def shutdown(self) -> None:
        """Stop the daemon (the companion finishes its results)."""
        self.daemon.shutdown()


def make_daemon(tmp_path: Path, daq: Any = None, rig: RigConfig = RIG, **overrides: Any) -> InProcessLoop:
    """A started daemon without a socket; ``outbox`` collects what its companion would send."""
    daq = daq if daq is not None else RecordingDaq()
    daemon = LoopDaemon(loop_config(tmp_path, **overrides), rig, daq, front="manual")
    if isinstance(daq, RecordingDaq):
        daq.state_of = lambda: daemon.state.value
    daemon.start()
    loop = InProcessLoop(daemon)
    loop.pump()
    return loop


def send(daemon: InProcessLoop, message: BaseModel, identity: bytes = b"client") -> BaseModel | bytes:
    """Hand one message to the daemon; return its (first) reply."""
    before = len(daemon.outbox)
    daemon.handle_payload(identity, codec.encode(message))
    assert len(daemon.outbox) > before, f"no reply to {message}"
    return daemon.outbox[before][1]


def results(daemon: InProcessLoop) -> list[ResultMessage]:
    """Every result the daemon has sent, decoded."""
    out = []
    for _, item in daemon.outbox:
        if isinstance(item, bytes):
            reply = codec.decode_reply(item)
            assert isinstance(reply, ResultMessage)
            out.append(reply)
    return out


def run_until(daemon: InProcessLoop, predicate: Callable[[], bool], max_ticks: int = 20_000) -> None:
    """Tick in chunks of 50 until ``predicate`` holds; fail after ``max_ticks``."""
    ran = 0
    while not predicate():
        assert ran < max_ticks, f"condition not met within {max_ticks} ticks (state {daemon.state})"
        daemon.run(max_ticks=50)
        ran += 50


def hello_and_baseline(daemon: InProcessLoop, window_s: float = 0.05) -> ResultMessage:
    """Take the lease and measure a baseline; return its result."""
    send(daemon, Hello(id=1, client_id="test"))
    send(daemon, Baseline(id=2, eval_id="base", window_s=window_s))
    run_until(daemon, lambda: len(results(daemon)) >= 1)
    return results(daemon)[0]


def evaluate(daemon: InProcessLoop, law: LawSpec, eval_id: str = "e1", **fields: Any) -> ResultMessage:
    """Queue one law and tick until its result is sent."""
    reply = send(daemon, Evaluate(id=10, eval_id=eval_id, law=law, **fields))
    assert getattr(reply, "type", None) == "accepted", reply
    run_until(daemon, lambda: any(r.eval_id == eval_id for r in results(daemon)))
    return next(r for r in results(daemon) if r.eval_id == eval_id)
