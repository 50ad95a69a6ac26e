"""The tick thread: wait for the clock, read, one numba tick, write, record the sample, one frame.

Per tick: wait for the deadline (sleep then spin; the DAQ's sample clock on hardware),
read, run the kernel, write (OFF between evaluations, which also kicks a DAQmx watchdog),
copy the sample into the shared-memory ring (``rt_loop.daemon.ring``), and in the slack
before the next deadline apply at most one small frame from the companion (``frames.ToLoop``).
The state machine (rest -> settle -> window, FAULT) turns here, between ticks. Everything
else (the socket, results, traces, the spool, logs, ``status``) is the companion's
(``rt_loop.daemon.companion``), which reads the samples from the ring; this thread sends it
small frames (``frames.ToCompanion``). Each operation besides the tick is timed; the longest
is published in the ring's header (``tick_thread_longest_op_us`` in ``status``).

Unpaced (simulation only), phases run in blocks of ticks inside one numba call
(``rt_loop.daemon.unpaced``), and simulated time stands still while nothing is queued: the
same jobs on the same seed give the same results however long the loop sat idle.
"""

from __future__ import annotations

import select
import signal
import time
from collections import deque
from collections.abc import Callable
from functools import partial
from typing import Any, Literal
from uuid import uuid4

import numpy as np
import structlog

from hw_drivers.base import DaqBackend, DaqError
from hw_drivers.fused import fused_arguments, sim_tick, warm_up_fused
from hw_drivers.spin_tick import T_DONE, T_WAKE, new_times, spin_tick, warm_up_spin_tick
from protocol import codec
from protocol.constants import GUARD_MIN_TICKS, N_SENSORS
from protocol.errors import ErrorCode
from protocol.rig import RigConfig
from protocol.timeline import Clock, Phase, PhaseCountdown, seconds_to_ticks
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.frames import ToCompanion, ToLoop, pack_window_done
from rt_loop.daemon.link import Link, LinkClosedError
from rt_loop.daemon.queued import QueuedJob, unpack_enqueue
from rt_loop.daemon.realtime import (
    RealtimeReport,
    apply_realtime,
    collect_between_evaluations,
    default_cpu,
    drop_realtime,
    freeze_gc,
)
from rt_loop.daemon.ring import (
    DEFAULT_CAPACITY,
    H_DAQ_ERRORS,
    H_LATE_SAMPLES,
    H_LONGEST_OP_CPU_NS,
    H_LONGEST_OP_NS,
    H_OPS,
    H_OPS_OVER_TARGET,
    PHASE_NONE,
    PHASE_SETTLE,
    PHASE_WINDOW,
    SampleRing,
    record_sample,
)
from rt_loop.daemon.spawn import CompanionHandle, start_companion
from rt_loop.daemon.spool import check_writable
from rt_loop.daemon.states import LoopState, check_transition
from rt_loop.daemon.unpaced import run_ticks, warm_up_run_ticks
from rt_loop.law import kernel
from rt_loop.law import layout as L
from rt_loop.law.compile import OFF_LAW
from rt_loop.law.replay import replay_tick, warm_up_replay
from sim_plant.layout import D_M, D_V3

log = structlog.get_logger("rt_loop")

_HOUSEKEEPING_TICKS = 100
_BLOCK_TICKS = 4096
"""Longest block of unpaced ticks in one numba call (frames are applied between blocks)."""
_IDLE_WAIT_S = 0.05
"""Unpaced and idle: how long one wait for a frame from the companion lasts."""
OP_TARGET_NS = 100_000
"""The longest a tick-thread operation besides the tick should take (issue 10); longer ones are counted."""
Notifier = Callable[[str], Any]
Front = Literal["process", "thread", "manual"]


def _no_notify(_: str) -> None:
    return None


class LoopDaemon:
    """The ``lgpc loop`` process: construct, ``start()`` (DAQ, companion, warm-up, READY), ``run()``.

    ``front`` says where the companion runs: a forked process (``process``, the daemon), a
    thread of this process serving the socket (``thread``), or an object the caller pumps
    (``manual``, in-process tests without a socket: ``companion.pump()``).
    """

    def __init__(
        self,
        config: LoopConfig,
        rig: RigConfig,
        daq: DaqBackend,
        *,
        front: Front = "process",
        notify: Notifier = _no_notify,
        watchdog_s: float | None = None,
        ring_capacity: int = DEFAULT_CAPACITY,
    ) -> None:
        self.config = config
        self.rig = rig
        self.daq = daq
        self.notify = notify
        self.front: Front = front
        self.rate_hz = rig.sample_rate_hz
        self.period_ns = round(1e9 / self.rate_hz)
        self.margin_ns = int(config.sleep_margin_us * 1000)
        self.handle_slack_ns = int(config.handle_slack_us * 1000)
        self.loop_id = uuid4().hex[:12]
        self.companion: CompanionHandle | None = None
        self.link: Link | None = None
        self.companion_lost = False
        self.stop_reason: str | None = None
        self._enqueued_seq = 0
        self._mirror_dirty = True
        self.kstate = kernel.new_state()
        self.volts = np.zeros(max(daq.n_analog, N_SENSORS), dtype=np.float64)
        self.u = np.zeros(L.NL, dtype=np.uint8)
        self.line_view = self.kstate.i[L.I_LINE : L.I_LINE + L.NL]
        self.ring = SampleRing(self.volts.shape[0] - N_SENSORS, ring_capacity)
        self.p0_index = rig.auxiliary_index("reservoir_pressure")
        self._p0 = (0, 1.0, 0.0, 0.0)
        if self.p0_index is not None and config.rest_p0_recovered is not None:
            p0_channel = next(a for a in rig.auxiliary if a.role == "reservoir_pressure")
            self._p0 = (self.p0_index, p0_channel.gain_per_v, p0_channel.offset_v, config.rest_p0_recovered)
        self.clock = (
            Clock.HARDWARE if daq.hardware_timed else (Clock.SOFTWARE if config.paced else Clock.UNPACED)
        )
        self.realtime = RealtimeReport(requested=False)
        self.q_pa = rig.q.q_pa if rig.q.kind == "constant" and rig.q.q_pa is not None else 0.0
        self._pitot_volts: float | None = None
        self._calibrate(self.q_pa if self.q_pa > 0 else 1.0)
        if rig.q.pitot is not None:  # the kernel averages q over each window (ARCHITECTURE.md)
            pitot = rig.q.pitot
            kernel.set_pitot(
                self.kstate, len(rig.sensors), pitot.gain_pa_per_v, pitot.offset_v + pitot.wind_off_zero_v
            )
        # state machine and jobs
        self.state = LoopState.IDLE
        self.countdown = PhaseCountdown()
        self.queue: deque[QueuedJob] = deque()
        self.current: QueuedJob | None = None
        self._steps: deque[Callable[[], None]] = deque()
        self._transitions: list[tuple[str, str, str, int]] = []
        """Transitions since the last ``state`` snapshot, which carries them (the companion logs them)."""
        self.invalid_in_row = 0
        self.fault_reason: str | None = None
        self.shutting_down = False
        self.lease_client: str | None = None
        # what the tick runs
        self.law_i = OFF_LAW.law_i
        self.law_f = OFF_LAW.law_f
        self.replay_cmds: np.ndarray | None = None
        self.replay_n = 1
        self.in_window = False
        self.ring_job = 0
        self.ring_phase = PHASE_NONE
        self.rest_watch = False
        self.job_k = 0
        self.k = -1
        self.t0_ns = 0
        self.valves_off_k = 0
        # counters
        self.missed_total = 0
        self.daq_errors_total = 0
        self.ticks_run = 0
        self.longest_op_ns = 0
        self.op_max_ns: dict[str, int] = {}
        # housekeeping
        self._stop_signal: int | None = None
        self._next_housekeeping = 0
        self._collect_due = False
        self._outgoing: deque[tuple[str, dict[str, Any]] | bytes] = deque()
        self._watchdog_period_ns = int(min(1.0, watchdog_s / 2 if watchdog_s else 1.0) * 1e9)
        self._next_watchdog_ns = 0
        self._missed_at_last_ping = 0
        self._plant_diag = getattr(daq, "diag", None) if hasattr(daq, "plant_config") else None
        self._diag = self._plant_diag if self._plant_diag is not None else np.zeros(max(D_M, D_V3) + 1)
        self._m_index = D_M if self._plant_diag is not None else -1
        self.fused = fused_arguments(daq, self.volts) if config.fused_sim else None

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Check the directories, compile the kernels, start the companion, DAQ (valves OFF), RT, READY.

        A spool or trace directory that cannot be written raises ``StorageError`` before anything starts.
        """
        check_writable(self.config.spool_dir, "spool directory", "--spool-dir")
        check_writable(self.config.trace_dir, "trace directory", "--trace-dir")
        codec.probe()
        kernel.warm_up()
        warm_up_replay()
        ring = self.ring.arrays
        scratch = SampleRing(ring.n_extra, capacity=4).arrays
        record_sample(
            scratch.header,
            scratch.ints,
            scratch.floats,
            scratch.diag,
            scratch.lines,
            0,
            0,
            0,
            0,
            0,
            False,
            self.kstate.f.copy(),
            self.volts.copy(),
            self.u.copy(),
            self._diag.copy(),
            self._m_index,
            D_V3,
        )
        if self.fused is not None:
            warm_up_fused(self.fused)
            if self.clock is Clock.SOFTWARE:
                warm_up_spin_tick(self.fused)
            if self.clock is Clock.UNPACED:
                warm_up_run_ticks(self.fused, ring.n_extra, self._m_index, D_V3)
        rt_wanted = self.config.realtime and self.clock is not Clock.UNPACED
        cpu = self.config.cpu if self.config.cpu is not None else default_cpu()
        self.companion = start_companion(
            self.front, self.config, self.rig, self.ring, (self.loop_id, self.rate_hz, self.clock), cpu
        )
        self.link = self.companion.link
        try:
            self.companion.wait_ready()
        except BaseException:
            self.companion.stop()
            self.companion = None
            self.link = None
            raise
        self.daq.start()
        self.daq.write(self.u)
        self.daq.safe_state()
        self.realtime = apply_realtime(
            enabled=rt_wanted,
            priority=self.config.rt_priority,
            cpu=cpu,
            mlock=self.config.mlock,
            timer_slack_ns=self.config.timer_slack_ns,
        )
        self._publish_state()
        self._flush_outgoing()
        log.info(
            "loop_ready",
            endpoint=self.endpoint,
            daq=self.config.daq,
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            realtime_missing=self.realtime.missing,
            loop_id=self.loop_id,
            companion_pid=self.companion.pid,
            daq_lines=self._daq_lines(),
        )
        if self.config.freeze_gc and self.clock is not Clock.UNPACED:
            freeze_gc(self.realtime)
        if self.config.ready_file is not None:
            tmp = self.config.ready_file.with_name(self.config.ready_file.name + ".tmp")
            tmp.write_text(self.endpoint + "\n")
            tmp.replace(self.config.ready_file)
        self.notify("READY=1")
        self.t0_ns = time.perf_counter_ns() + self.period_ns
        self.k = -1

    @property
    def phase(self) -> Phase | None:
        """The timeline's phase (None while no evaluation is under way)."""
        return self.countdown.phase

    @property
    def endpoint(self) -> str:
        """The bound endpoint (the real port when the configured one was ``*``); empty without a socket."""
        return self.companion.endpoint if self.companion is not None else ""

    def _daq_lines(self) -> list[int]:
        """The lines the DAQ holds now (its latch when it has one, else the last write)."""
        latched = getattr(self.daq, "latched_lines", None)
        return [int(v) for v in (latched if latched is not None else self.u)]

    def install_signal_handlers(self) -> None:
        """SIGINT/SIGTERM only set a flag; the loop stops at the next tick boundary."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self._stop_signal = signum
        self.stop_reason = f"signal {signal.Signals(signum).name}"

    def request_stop(self, reason: str = "stop requested") -> None:
        """Stop at the next tick (what the signal handlers do, without a signal)."""
        self._stop_signal = 0
        self.stop_reason = reason

    def run(self, max_ticks: int | None = None) -> None:
        """Tick until a stop is requested (or ``max_ticks`` more ticks); valves OFF on any exception.

        Unpaced and idle the loop does not tick; ``run(max_ticks)`` then returns once no frame
        is waiting (so an in-process caller can pump its companion).
        """
        try:
            if self.clock is Clock.UNPACED:
                self._run_unpaced(max_ticks)
            else:
                self._run_paced(max_ticks)
            self._flush_outgoing()
        except BaseException:
            self.daq.safe_state()
            log.exception("loop_crashed", tick=self.k, state=self.state.value)
            raise

    def shutdown(self) -> None:
        """Refuse new work, valves OFF, stop the DAQ, let the companion finish its results, close the link."""
        self.shutting_down = True
        self.notify("STOPPING=1")
        self.daq.safe_state()
        self.kstate.i[L.I_LINE : L.I_LINE + L.NL] = 0
        drop_realtime(self.realtime)
        signal_number = self._stop_signal if self._stop_signal else None
        log.info(
            "loop_stopping",
            signal=signal_number,
            reason=self.stop_reason or "shutdown",
            state=self.state.value,
            tick=self.k,
            daq_lines=self._daq_lines(),
        )
        try:
            self.daq.close()
        except DaqError as exc:
            log.error("daq_close_failed", error=str(exc))
        companion = self.companion
        if companion is not None:
            if self.link is not None and not self.link.peer_gone:
                self._publish_state()
                self._flush_outgoing()
            companion.stop()
            self.companion = None
        log.info(
            "loop_stopped",
            unacked=len(list(self.config.spool_dir.glob("*.msgpack"))),
            ticks=self.ticks_run,
            missed=self.missed_total,
        )

    # ------------------------------------------------------------------ the tick

    def _run_paced(self, max_ticks: int | None) -> None:
        daq = self.daq
        sf = self.kstate.f
        si = self.kstate.i
        volts = self.volts
        u = self.u
        period = self.period_ns
        hardware = self.clock is Clock.HARDWARE
        pc = time.perf_counter_ns
        link = self.link
        assert link is not None
        slack = self.handle_slack_ns
        fused = self.fused
        spin_fused: Any = spin_tick
        ring = self.ring.arrays
        rh, ri, rf, rd, rl = ring.header, ring.ints, ring.floats, ring.diag, ring.lines
        record: Any = record_sample
        diag = self._diag
        m_index = self._m_index
        times = new_times()
        stop_at = None if max_ticks is None else self.ticks_run + max_ticks
        anchor_ns = pc()
        anchor_k = self.k + 1
        while self._stop_signal is None and (stop_at is None or self.ticks_run < stop_at):
            k = self.k + 1
            self.k = k
            in_numba = not hardware and fused is not None and self.replay_cmds is None
            if in_numba:
                deadline = self.t0_ns + k * period
                self._sleep_serving(deadline, link, spin=False)
                spin_fused(
                    fused, self.law_i, self.law_f, sf, si, self.job_k, self.in_window, u, deadline, times
                )
                wake = int(times[T_WAKE])
                done = int(times[T_DONE])
            else:
                if not hardware:
                    deadline = self.t0_ns + k * period
                    wake = self._sleep_serving(deadline, link)
                self._read_tick_write()
                if hardware:
                    wake = pc()
                    deadline = anchor_ns + (k - anchor_k) * period
                    if wake < deadline:
                        anchor_ns = wake
                        anchor_k = k
                        deadline = wake
                    elif wake - deadline > period:
                        # the sample clock skipped edges in a stall (the DAQ counts them as late):
                        # this tick is late; the next ones follow the clock again from here
                        anchor_ns = wake
                        anchor_k = k
                done = pc()
            lateness = wake - deadline
            missed = done > deadline + period
            record(
                rh,
                ri,
                rf,
                rd,
                rl,
                k,
                self.ring_job,
                self.ring_phase,
                lateness,
                done - wake,
                missed,
                sf,
                volts,
                u,
                diag,
                m_index,
                D_V3,
            )
            self._after_tick(missed)
            if self._steps and deadline + period - pc() > slack:
                self._timed("step", self._run_step)
            elif link.readable() and deadline + period - pc() > slack:
                self._timed("frame", self._service_one)
            if self._outgoing and deadline + period - pc() > slack:
                self._timed("send", self._flush_one)
            if self.ticks_run >= self._next_housekeeping:
                if deadline + period - pc() > slack:
                    self._timed("housekeeping", self._housekeeping)
                    self._next_housekeeping = self.ticks_run + _HOUSEKEEPING_TICKS
                else:
                    self._next_housekeeping = self.ticks_run + 1
            if self._mirror_dirty and deadline + period - pc() > slack:
                self._timed("state", self._publish_state)
            elif self._collect_due and not self.in_window and deadline + period - pc() > slack:
                self._collect_due = False
                self._timed("gc", collect_between_evaluations)
            _ = daq

    def _run_unpaced(self, max_ticks: int | None) -> None:
        """Ticks while there is work, in numba blocks on the fused path; stand still while idle."""
        link = self.link
        assert link is not None
        ring = self.ring
        stop_at = None if max_ticks is None else self.ticks_run + max_ticks
        while self._stop_signal is None and (stop_at is None or self.ticks_run < stop_at):
            self._flush_outgoing()
            if link.readable():
                self._service_one()
                if self._mirror_dirty:
                    self._publish_state()
                continue
            if self._mirror_dirty:
                self._publish_state()
            if self.ticks_run >= self._next_housekeeping:
                self._housekeeping()
                self._next_housekeeping = self.ticks_run + _HOUSEKEEPING_TICKS
            if not self._has_work():
                if max_ticks is not None:
                    return
                self._flush_outgoing()
                link.flush()
                link.wait_readable(int(_IDLE_WAIT_S * 1000))
                if link.peer_gone and not link.readable():
                    self._companion_gone()
                continue
            self._flush_outgoing()
            room = ring.free()
            if room <= 0:
                select.select([link.fd], [], [], 0.0005)
                if link.peer_gone:
                    self._companion_gone()
                continue
            # idle and closing the lines: one tick at a time, so the loop stops the tick they are OFF
            n = 1 if self.current is None else min(room, _BLOCK_TICKS, max(1, self.countdown.left))
            if stop_at is not None:
                n = min(n, stop_at - self.ticks_run)
            if self.fused is not None and self.replay_cmds is None and not self.rest_watch and n > 1:
                self._unpaced_block(n)
            else:
                self._unpaced_tick()

    def _has_work(self) -> bool:
        """Unpaced: something to tick for (a job, or lines still closing through the guard)."""
        return self.current is not None or bool(self.line_view.any())

    def _unpaced_block(self, n: int) -> None:
        ring = self.ring.arrays
        block: Any = run_ticks
        block(
            self.fused,
            self.law_i,
            self.law_f,
            self.kstate.f,
            self.kstate.i,
            self.job_k,
            self.in_window,
            self.u,
            ring.header,
            ring.ints,
            ring.floats,
            ring.diag,
            ring.lines,
            self.k + 1,
            self.ring_job,
            self.ring_phase,
            self._m_index,
            D_V3,
            n,
        )
        self.k += n
        self.ticks_run += n
        self.job_k += n
        if self.countdown.advance(n):
            self._phase_end()

    def _unpaced_tick(self) -> None:
        pc = time.perf_counter_ns
        self.k += 1
        wake = pc()
        if self.fused is not None and self.replay_cmds is None:
            tick: Any = sim_tick
            tick(
                self.fused,
                self.law_i,
                self.law_f,
                self.kstate.f,
                self.kstate.i,
                self.job_k,
                self.in_window,
                self.u,
            )
        else:
            self._read_tick_write()
        done = pc()
        ring = self.ring.arrays
        record: Any = record_sample
        record(
            ring.header,
            ring.ints,
            ring.floats,
            ring.diag,
            ring.lines,
            self.k,
            self.ring_job,
            self.ring_phase,
            0,
            done - wake,
            False,
            self.kstate.f,
            self.volts,
            self.u,
            self._diag,
            self._m_index,
            D_V3,
        )
        self._after_tick(False)

    def _read_tick_write(self) -> None:
        """The three-call tick: read (NaN on a read error), kernel or replay, write (FAULT if it fails)."""
        volts = self.volts
        try:
            self.daq.read_into(volts)
        except DaqError:
            volts.fill(np.nan)
            self._daq_read_error()
        if self.replay_cmds is None:
            kernel.tick(
                self.law_i,
                self.law_f,
                self.kstate.f,
                self.kstate.i,
                volts,
                self.job_k,
                self.in_window,
                self.u,
            )
        else:
            replay_tick(
                self.law_i,
                self.kstate.f,
                self.kstate.i,
                volts,
                self.replay_cmds,
                self.job_k % self.replay_n,
                self.in_window,
                self.u,
            )
        try:
            self.daq.write(self.u)
        except DaqError as exc:
            self._enter_fault(f"DAQ write failed: {exc}")

    def _after_tick(self, missed: bool) -> None:
        """Counters and the timeline after one tick (the ring already holds its record)."""
        self.ticks_run += 1
        if missed:
            self.missed_total += 1
            if self.in_window and self.current is not None:
                self.current.window_missed += 1
        self.job_k += 1
        ended = self.countdown.advance()
        if self.rest_watch and self._p0_recovered():
            ended = True
        if ended:
            self._timed("phase", self._phase_end)

    def _flush_one(self) -> None:
        self._flush_outgoing(1)

    def _timed(self, what: str, operation: Callable[[], Any]) -> None:
        """Run one tick-thread operation; keep the longest wall time (overall, per kind) and CPU time.

        The CPU time (this thread's) tells the operation's own work from time the CPU was taken
        away meanwhile (the hypervisor on a VM, an interrupt).
        """
        start = time.perf_counter_ns()
        cpu_start = time.thread_time_ns()
        operation()
        cpu = time.thread_time_ns() - cpu_start
        elapsed = time.perf_counter_ns() - start
        header = self.ring.arrays.header
        header[H_OPS] += 1
        if elapsed > OP_TARGET_NS:
            header[H_OPS_OVER_TARGET] += 1
        if cpu > header[H_LONGEST_OP_CPU_NS]:
            header[H_LONGEST_OP_CPU_NS] = cpu
        if elapsed > self.op_max_ns.get(what, 0):
            self.op_max_ns[what] = elapsed
            if elapsed > self.longest_op_ns:
                self.longest_op_ns = elapsed
                header[H_LONGEST_OP_NS] = elapsed

    def _sleep_serving(self, deadline_ns: int, link: Link, spin: bool = True) -> int:
        """Sleep-then-spin to the deadline, applying frames that arrive while there is time for them.

        The sleep is a select() on the link's descriptor, so a frame is applied within tens of
        microseconds instead of at the end of the next tick; only with ``handle_slack_us`` plus the
        sleep margin left before the deadline. ``spin=False`` returns at the margin (``spin_tick``
        spins the rest itself).
        """
        pc = time.perf_counter_ns
        margin = self.margin_ns
        budget = self.handle_slack_ns + margin
        fd = [link.fd]
        while True:
            now = pc()
            remaining = deadline_ns - now - margin
            if remaining <= 0:
                break
            if self._steps or link.readable():
                if deadline_ns - now > budget:
                    if self._steps:
                        self._timed("step", self._run_step)
                    else:
                        self._timed("frame", self._service_one)
                    continue
                time.sleep(remaining * 1e-9)
                break
            select.select(fd, (), (), remaining * 1e-9)
        now = pc()
        while spin and now < deadline_ns:
            now = pc()
        return now

    def _p0_recovered(self) -> bool:
        """True once the reservoir-pressure auxiliary reads at least ``rest_p0_recovered``."""
        index, gain, offset, threshold = self._p0
        return bool(gain * (self.volts[index] - offset) >= threshold)

    def _daq_read_error(self) -> None:
        self.daq_errors_total += 1
        self.ring.arrays.header[H_DAQ_ERRORS] = self.daq_errors_total
        job = self.current
        if job is not None and job.started:
            job.daq_errors += 1
            if job.daq_errors > self.config.fault_daq_errors:
                self._enter_fault(f"{job.daq_errors} DAQ read errors during {job.eval_id}")

    # ------------------------------------------------------------------ state machine

    def _send(self, kind: ToCompanion, **fields: Any) -> None:
        """Queue a frame for the companion; it leaves in a later slack (``_flush_outgoing``)."""
        self._outgoing.append((kind.value, fields))

    def _flush_outgoing(self, limit: int | None = None) -> None:
        """Encode and write queued frames to the link (at most ``limit``; all with None)."""
        link = self.link
        outgoing = self._outgoing
        if link is None:
            outgoing.clear()
            return
        sent = 0
        while outgoing and (limit is None or sent < limit):
            frame = outgoing.popleft()
            if isinstance(frame, bytes):
                link.send_body(frame)
            else:
                link.send(frame[0], **frame[1])
            sent += 1

    def _transition(self, target: LoopState, reason: str) -> None:
        check_transition(self.state, target)
        self._mirror_dirty = True
        self._transitions.append((self.state.value, target.value, reason, self.k))
        self.state = target

    def _run_off(self) -> None:
        self.law_i = OFF_LAW.law_i
        self.law_f = OFF_LAW.law_f
        self.replay_cmds = None
        self.replay_n = 1
        self.in_window = False
        self.ring_job = 0
        self.ring_phase = PHASE_NONE

    def _begin_rest(self, reason: str) -> None:
        """Pick the next job and rest before it (the rest shrinks by the time valves were already OFF).

        Unpaced, the rest ends ``max(guard, rest)`` ticks after the valves went OFF whether the loop
        waited idle in between or not (idle does not tick), so results do not depend on idle time.
        """
        self.current = self.queue.popleft()
        rest_ticks = seconds_to_ticks(self.config.effective_rest_s, self.rate_hz)
        already = self.k - self.valves_off_k
        if self.clock is Clock.UNPACED:
            self.countdown.enter(Phase.REST, max(GUARD_MIN_TICKS, rest_ticks) - already)
        else:
            self.countdown.enter(Phase.REST, max(GUARD_MIN_TICKS, rest_ticks - already))
        self.rest_watch = self.p0_index is not None and self.config.rest_p0_recovered is not None
        self._transition(LoopState.REST, reason)
        if self.countdown.left <= 0:
            self._start_job(self.current)

    def _idle(self, reason: str) -> None:
        self.current = None
        self.countdown.enter(None)
        self.rest_watch = False
        self._transition(LoopState.IDLE, reason)

    def _phase_end(self) -> None:
        state = self.state
        if state is LoopState.REST:
            job = self.current
            if job is None:
                self.countdown.enter(Phase.REST)
                return
            self._start_job(job)
        elif state in (LoopState.BASELINE, LoopState.EVALUATING) and self.countdown.phase is Phase.SETTLE:
            self._start_window()
        elif self.countdown.phase is Phase.WINDOW:
            self._end_window()
        else:
            self.countdown.enter(self.countdown.phase)

    def _start_job(self, job: QueuedJob) -> None:
        self.rest_watch = False
        self._update_q()
        job.q_pa = self.q_pa
        job.rest_s = (self.k - self.valves_off_k) / self.rate_hz
        job.started_unix = time.time()
        job.started = True
        self.law_i = job.law_i
        self.law_f = job.law_f
        if job.replay is not None:
            self.replay_cmds = job.replay
            self.replay_n = int(job.replay.shape[0])
        self.job_k = 0
        self.ring_job = job.seq
        self.ring_phase = PHASE_SETTLE
        job.first_sample_index = self.k + 1 + job.settle_ticks
        self._transition(LoopState.BASELINE if job.kind == "baseline" else LoopState.EVALUATING, job.eval_id)
        self.countdown.enter(Phase.SETTLE, job.settle_ticks)
        if job.settle_ticks == 0:
            self._start_window()

    def _start_window(self) -> None:
        job = self.current
        assert job is not None
        kernel.reset_accumulators(self.kstate)
        job.window_missed = 0
        job.first_sample_index = self.k + 1
        job.late_samples_start = self.daq.late_samples
        self.in_window = True
        self.ring_phase = PHASE_WINDOW
        self.countdown.enter(Phase.WINDOW, job.window_ticks)

    def _window_done(self, job: QueuedJob) -> None:
        """Tell the companion the job's window ended: counters and the kernel's raw accumulators.

        One binary frame (``frames.pack_window_done``); the accumulators travel as bytes
        (``kernel.window_stats`` turns them into numbers in the companion).
        """
        job.late_samples = self.daq.late_samples - job.late_samples_start
        self.ring.arrays.header[H_LATE_SAMPLES] = self.daq.late_samples
        sf, si = self.kstate.f, self.kstate.i
        frame = pack_window_done(
            seq=job.seq,
            eval_id=job.eval_id,
            last_k=self.k,
            acc_f=sf[L.F_ACC_MEAN : L.F_ACC_END].tobytes(),
            acc_i=si[L.I_WINDOW_TICKS : L.I_ACC_END].tobytes(),
            window_missed=job.window_missed,
            late_samples=job.late_samples,
            daq_errors=job.daq_errors,
            rest_s=job.rest_s,
            q_pa=job.q_pa,
            started_unix=job.started_unix,
            first_sample_index=job.first_sample_index,
            notes=job.notes,
        )
        self._outgoing.append(frame)
        bad_signals = si[L.I_NONFINITE] or si[L.I_SATURATED] or job.daq_errors or job.late_samples
        self.invalid_in_row = self.invalid_in_row + 1 if bad_signals else 0

    def _end_window(self) -> None:
        """The window's last tick: valves OFF (through the guard) and report; the rest in the next slack."""
        job = self.current
        assert job is not None
        self._run_off()
        self.valves_off_k = self.k
        self.countdown.enter(Phase.STOP)
        self._window_done(job)
        self._defer(self._after_window)

    def _after_window(self) -> None:
        """FAULT on too many misses or bad results in a row, else rest before the next job or idle."""
        job = self.current
        if job is None or self.countdown.phase is not Phase.STOP:
            return
        if self.state is not LoopState.FAULT:
            if job.window_missed > self.config.fault_missed_per_window:
                self.current = None
                self._enter_fault(
                    f"{job.window_missed} missed deadlines in the window of {job.eval_id} "
                    f"(fault_missed_per_window = {self.config.fault_missed_per_window})"
                )
                return
            if self.invalid_in_row >= self.config.fault_invalid_in_row:
                self.current = None
                self._enter_fault(
                    f"{self.invalid_in_row} results in a row with bad sensor or DAQ data "
                    f"(last: {job.eval_id})"
                )
                return
        if self.queue:
            self._begin_rest(f"{job.eval_id} done")
        else:
            self._idle(f"{job.eval_id} done")
        self._collect_due = self.clock is not Clock.UNPACED

    def _enter_fault(self, reason: str) -> None:
        """Valves OFF at once (not through the guard), drop the queue, keep any window measured so far."""
        self.daq.safe_state()
        if self.state is LoopState.FAULT:
            return
        si = self.kstate.i
        si[L.I_LINE : L.I_LINE + L.NL] = 0
        si[L.I_REQUEST : L.I_REQUEST + L.NL] = 0
        si[L.I_TICKS_IN_STATE : L.I_TICKS_IN_STATE + L.NL] = GUARD_MIN_TICKS
        self.u[:] = 0
        job = self.current
        if job is not None and self.countdown.phase is Phase.WINDOW:
            job.notes.append(f"fault: {reason}")
            self._window_done(job)
        elif job is not None and self.countdown.phase is not Phase.STOP:
            self._reject_dropped(job, ErrorCode.FAULT, f"the loop entered FAULT: {reason}")
        self._run_off()
        self.valves_off_k = self.k
        self.fault_reason = reason
        for queued in self.queue:
            self._reject_dropped(queued, ErrorCode.FAULT, f"the loop entered FAULT: {reason}")
        self.queue.clear()
        self.current = None
        self.rest_watch = False
        self.countdown.enter(None)
        self._transition(LoopState.FAULT, reason)

    def _reject_dropped(self, job: QueuedJob, code: ErrorCode, message: str) -> None:
        self._send(
            ToCompanion.DROPPED,
            seq=job.seq,
            eval_id=job.eval_id,
            code=code.value,
            message=message,
        )

    # ------------------------------------------------------------------ the companion's frames

    def _service_one(self) -> None:
        """Read one frame; an ``enqueue`` is unpacked here and queued in the next slack (``_defer``)."""
        link = self.link
        assert link is not None
        try:
            frame = link.receive()
        except LinkClosedError:
            if not self.companion_lost:
                self._companion_gone()
            return
        if frame is None:
            return
        if isinstance(frame, bytes):
            try:
                job = unpack_enqueue(frame)
            except ValueError as exc:
                self._send(ToCompanion.EVENT, event="link_frame_unknown", frame_kind=str(exc))
                return
            self._defer(partial(self._apply_enqueue, job))
            return
        self._apply_frame(frame)

    def _defer(self, step: Callable[[], None]) -> None:
        """Run ``step`` in a later slack, one per tick and before any frame; unpaced, at once.

        Splits work that used to be one long operation (a window's end, an enqueue) into pieces
        that each fit a tick's slack; ticks may run between the pieces, never a frame.
        """
        if self.clock is Clock.UNPACED:
            step()
        else:
            self._steps.append(step)

    def _run_step(self) -> None:
        self._steps.popleft()()

    def _apply_frame(self, frame: dict[str, Any]) -> None:
        """Act on one frame from the companion (``frames.ToLoop``)."""
        kind = frame["kind"]
        if kind == ToLoop.LEASE:
            if frame["client_id"] is None:
                self._lease_lapsed()
            else:
                self.lease_client = frame["client_id"]
                self._mirror_dirty = True
        elif kind == ToLoop.ABORT:
            aborted = self._abort(frame["eval_id"])
            self._send(ToCompanion.REPLY, token=frame["token"], aborted=aborted)
        elif kind == ToLoop.RESET:
            done = self.state is LoopState.FAULT
            if done:
                self.fault_reason = None
                self.invalid_in_row = 0
                self._transition(LoopState.IDLE, "reset")
            self._send(ToCompanion.REPLY, token=frame["token"], reset=done, state=self.state.value)
        elif kind == ToLoop.FAULT:
            self._enter_fault(frame["reason"])
        elif kind == ToLoop.STOP:
            self.request_stop(frame["reason"])
        else:
            self._send(ToCompanion.EVENT, event="link_frame_unknown", frame_kind=str(kind))

    def _apply_enqueue(self, job: QueuedJob) -> None:
        """Queue a job the companion accepted (or reject it if the loop stopped or faulted meanwhile)."""
        self._enqueued_seq = job.seq
        self._mirror_dirty = True
        if self.shutting_down:
            self._reject_dropped(job, ErrorCode.SHUTTING_DOWN, "the loop is stopping")
        elif self.state is LoopState.FAULT:
            self._reject_dropped(
                job, ErrorCode.FAULT, f"the loop is in FAULT ({self.fault_reason}); send reset"
            )
        else:
            self.queue.append(job)
            if self.state is LoopState.IDLE:
                self._begin_rest(f"{job.eval_id} queued")

    def _abort(self, eval_id: str | None) -> list[str]:
        self._mirror_dirty = True
        aborted = [job.eval_id for job in self.queue if eval_id is None or job.eval_id == eval_id]
        self.queue = deque(job for job in self.queue if eval_id is not None and job.eval_id != eval_id)
        job = self.current
        if job is not None and (eval_id is None or job.eval_id == eval_id):
            aborted.insert(0, job.eval_id)
            if job.started:
                self._run_off()
                self.valves_off_k = self.k
            if self.queue and self.state is LoopState.REST:
                self.current = self.queue.popleft()
                self.countdown.left = max(self.countdown.left, GUARD_MIN_TICKS)
            elif self.queue:
                self._begin_rest(f"{job.eval_id} aborted")
            else:
                self._idle(f"{job.eval_id} aborted")
        return aborted

    def _lease_lapsed(self) -> None:
        """Drop the queue; a running evaluation finishes and its result is kept."""
        self.lease_client = None
        self._mirror_dirty = True
        self.queue.clear()
        job = self.current
        if job is not None and not job.started:
            self._idle("lease lapsed before the next evaluation started")

    def _publish_state(self) -> None:
        """Send the companion what admission, ``welcome`` and ``status`` read: state, jobs, FAULT, ops."""
        if self.link is None:
            return
        self._mirror_dirty = False
        job = self.current
        self._send(
            ToCompanion.STATE,
            state=self.state.value,
            phase=self.countdown.phase,
            fault_reason=self.fault_reason,
            shutting_down=self.shutting_down,
            clock=self.clock,
            q_pa=self.q_pa,
            realtime_granted=self.realtime.granted,
            realtime_missing=list(self.realtime.missing),
            enqueued_seq=self._enqueued_seq,
            current=None if job is None else [job.seq, job.eval_id, job.kind],
            queued=[[queued.seq, queued.eval_id, queued.kind] for queued in self.queue],
            op_max_us={what: ns / 1000 for what, ns in self.op_max_ns.items()},
            transitions=self._transitions,
        )
        self._transitions = []

    def _companion_gone(self) -> None:
        """No one can reach the loop any more: stop (valves OFF); the companion kept the spool."""
        self.companion_lost = True
        how = self.companion.exit_description() if self.companion is not None else "unknown"
        log.error(
            "companion_lost",
            detail=f"the companion process {how}; the loop stops with the valves OFF (exit 1)",
            tick=self.k,
            state=self.state.value,
        )
        self.daq.safe_state()
        self.request_stop(f"companion lost: {how}")

    # ------------------------------------------------------------------ housekeeping

    def _housekeeping(self) -> None:
        """Every 100 ticks: flush the link, notice a lost companion, sample the Pitot, systemd watchdog."""
        link = self.link
        assert link is not None
        link.flush()
        if link.peer_gone and not link.readable() and not self.companion_lost:
            self._companion_gone()
        if self.rig.q.pitot is not None and self.ticks_run > 0:
            self._sample_pitot()
        now_ns = time.perf_counter_ns()
        if now_ns >= self._next_watchdog_ns:
            self._watchdog(now_ns)

    def _watchdog(self, now_ns: int) -> None:
        """WATCHDOG=1 only while the last period missed few deadlines (and not in FAULT)."""
        self._next_watchdog_ns = now_ns + self._watchdog_period_ns
        missed = self.missed_total - self._missed_at_last_ping
        self._missed_at_last_ping = self.missed_total
        allowed = self.config.watchdog_missed_per_s * self._watchdog_period_ns / 1e9
        if missed <= allowed and self.state is not LoopState.FAULT:
            self.notify("WATCHDOG=1")

    def _sample_pitot(self) -> None:
        """Pitot volts every housekeeping (50 ms), averaged over about a second; the first one calibrates."""
        value = float(self.volts[len(self.rig.sensors)])
        if np.isfinite(value):
            previous = self._pitot_volts
            self._pitot_volts = value if previous is None else previous + 0.05 * (value - previous)
            if previous is None:
                self._update_q()

    def _update_q(self) -> None:
        pitot = self.rig.q.pitot
        if pitot is None or self._pitot_volts is None:
            return
        q = pitot.gain_pa_per_v * (self._pitot_volts - pitot.offset_v - pitot.wind_off_zero_v)
        if np.isfinite(q) and q > 0:
            self.q_pa = float(q)
            self._calibrate(self.q_pa)

    def _calibrate(self, q_pa: float) -> None:
        scale, bias = self.rig.cp_calibration(q_pa)
        kernel.set_calibration(
            self.kstate,
            np.asarray(scale),
            np.asarray(bias),
            np.asarray([s.min_v for s in self.rig.sensors]),
            np.asarray([s.max_v for s in self.rig.sensors]),
            q_pa=q_pa,
        )


__all__ = ["Front", "LoopDaemon"]
