"""Paced evaluations on NidaqmxDaq over the timed DAQmx fake: does any evaluation trip the 50 ms watchdog?

The loop (companion on, traces on) runs in this process on the fake's 2 kHz sample clock;
a LoopClient queues short evaluations (keeping two queued) and acks each result. Printed:
``fake_daqmx_watchdog_expiries`` (target 0), the evaluations done, late waits and missed
samples reported by the fake's sample clock, and the loop's own missed deadlines and FAULT.

    python bench/daqmx_watchdog.py [--evaluations 60] [--window-s 0.05]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from protocol.law import LawSpec
from protocol.rig import RigConfig

if TYPE_CHECKING:
    from learner.client import LoopClient
    from rt_loop.daemon.config import LoopConfig

PERIODIC = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
"""H(h7 + h7): the lines switch at 333 Hz, so every tick writes something new."""


@dataclass(frozen=True)
class WatchdogRun:
    """What the paced runs on the timed fake saw (one loop start per watchdog expiry)."""

    evaluations: int
    traces: int
    loop_starts: int
    watchdog_expiries: int
    expiry_gaps_ms: list[float]
    late_waits: int
    missed_samples: int
    loop_missed_deadlines: int
    fault_reasons: list[str]
    wall_s: float


@dataclass(frozen=True)
class _Session:
    evaluations: int
    missed_deadlines: int
    fault_reason: str | None


def _submit(client: LoopClient, index: int, window_s: float) -> list[str]:
    """Even indices a traced baseline, odd ones the traced periodic law (queued behind a baseline).

    A law is refused while no valid baseline exists and none is queued; a stalled loop's baselines
    are invalid (late samples), so a law refused for that gets a fresh baseline queued before it.
    """
    from learner.client import LoopRejectedError
    from protocol.errors import ErrorCode

    if index % 2 == 0:
        return [client.baseline(window_s=window_s, record_trace=True)]
    try:
        return [client.submit(PERIODIC, window_s=window_s, record_trace=True)]
    except LoopRejectedError as exc:
        if exc.code != ErrorCode.NO_BASELINE:
            raise
    baseline = client.baseline(window_s=window_s, record_trace=True)
    return [baseline, client.submit(PERIODIC, window_s=window_s, record_trace=True)]


def _session(config: LoopConfig, rig: RigConfig, evaluations: int, timeout_s: float) -> _Session:
    """One loop lifetime: evaluate until ``evaluations`` results are acked or the loop faults."""
    from hw_drivers.nidaqmx_daq import NidaqmxDaq
    from learner.client import LoopClient, LoopRejectedError
    from rt_loop.daemon.loop import LoopDaemon

    window_s = config.window_s
    done = 0
    daemon = LoopDaemon(config, rig, NidaqmxDaq(rig))
    daemon.start()
    ticking = threading.Thread(target=daemon.run, name="tick", daemon=True)
    ticking.start()
    try:
        with LoopClient("watchdog-bench", timeout_s=timeout_s) as client:
            client.connect(daemon.endpoint)
            client.hello()
            pending: list[str] = []
            submitted = 0
            try:
                while done < evaluations:
                    while submitted < evaluations and len(pending) < 2:
                        pending.extend(_submit(client, submitted, window_s))
                        submitted += 1
                    client.ack(client.wait_result(pending.pop(0)).result_id)
                    done += 1
            except LoopRejectedError as exc:
                if exc.code != "fault":
                    raise
            status = client.status()
    finally:
        daemon.request_stop()
        ticking.join(timeout=timeout_s)
        daemon.shutdown()
    return _Session(done, status.missed_deadlines, status.fault_reason)


def paced_run(
    workdir: Path,
    *,
    evaluations: int = 60,
    window_s: float = 0.05,
    settle_s: float = 0.01,
    stop_at_first_expiry: bool = False,
    timeout_s: float = 30.0,
) -> WatchdogRun:
    """``evaluations`` traced evaluations (baselines and laws) through paced loops on the fake.

    A watchdog expiry faults the loop (the device holds the lines OFF until the DAQ is started
    again), so the loop is started again and the run goes on, unless ``stop_at_first_expiry``.
    """
    from rt_loop.daemon.config import LoopConfig
    from tests.fakes.daqmx_clock import FakeDaqmx, installed

    rig = RigConfig.model_validate({})
    q_pa = rig.q.q_pa if rig.q.q_pa is not None else 137.8
    fake = FakeDaqmx(timed=True, sample_volts=rig.volts_for_cp(-0.2, 0, q_pa))
    fake.log_events = False
    done = starts = missed = 0
    faults: list[str] = []
    started = time.perf_counter()
    with installed(fake):
        while done < evaluations and starts <= evaluations:
            config = LoopConfig(
                daq="nidaqmx",
                paced=True,
                realtime=False,
                freeze_gc=False,
                endpoint="tcp://127.0.0.1:*",
                rest_s=0.0,
                settle_s=settle_s,
                window_s=window_s,
                min_baseline_window_s=window_s,
                fault_invalid_in_row=1000,
                spool_dir=workdir / f"spool-{starts}",
                trace_dir=workdir / "traces",
            )
            session = _session(config, rig, evaluations - done, timeout_s)
            starts += 1
            done += session.evaluations
            missed += session.missed_deadlines
            if session.fault_reason is not None:
                faults.append(session.fault_reason.splitlines()[0])
            if session.fault_reason is None or (stop_at_first_expiry and fake.watchdog_expiries):
                break
    return WatchdogRun(
        evaluations=done,
        traces=sum(1 for _ in (workdir / "traces").rglob("*.h5")),
        loop_starts=starts,
        watchdog_expiries=fake.watchdog_expiries,
        expiry_gaps_ms=[gap / 1e6 for timer in fake.timers for gap in timer.expiries],
        late_waits=fake.clock.late_waits,
        missed_samples=fake.clock.missed_samples,
        loop_missed_deadlines=missed,
        fault_reasons=faults,
        wall_s=time.perf_counter() - started,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=60)
    parser.add_argument("--window-s", type=float, default=0.05)
    parser.add_argument("--settle-s", type=float, default=0.01)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="lgpc-watchdog-") as tmp:
        run = paced_run(
            Path(tmp), evaluations=args.evaluations, window_s=args.window_s, settle_s=args.settle_s
        )
    print(f"fake_daqmx_watchdog_expiries: {run.watchdog_expiries}")
    print(f"fake_daqmx_evaluations: {run.evaluations}")
    print(f"fake_daqmx_traces: {run.traces}")
    print(f"fake_daqmx_expiry_gap_max_ms: {max(run.expiry_gaps_ms, default=0.0):.1f}")
    print(f"fake_daqmx_late_waits: {run.late_waits}")
    print(f"fake_daqmx_missed_samples: {run.missed_samples}")
    print(f"fake_daqmx_loop_missed_deadlines: {run.loop_missed_deadlines}")
    print(f"fake_daqmx_loop_starts: {run.loop_starts}")
    for reason in sorted(set(run.fault_reasons)):
        print(f"# fault: {reason}")
    print(f"fake_daqmx_wall_s: {run.wall_s:.1f}")


if __name__ == "__main__":
    main()
