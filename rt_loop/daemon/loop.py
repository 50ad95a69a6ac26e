"""The loop daemon: one thread running the tick and the state machine; the protocol beside it.

Per tick: wait for the deadline (sleep then spin; the DAQ's sample clock on hardware), read,
run the kernel, write, time it. After the write, in the slack before the next deadline:
at most one message, then (every ``_HOUSEKEEPING_TICKS``) result finalisation (only once
the valves are OFF), logs and the systemd watchdog. With ``companion`` (the default) the
ZeroMQ socket, decoding, validation, compiling and the lease live in a forked companion
process (``rt_loop.daemon.companion``) and a "message" here is one frame of its link: a packed job,
a lease change or a forwarded request; without it this thread serves the socket itself.
Nothing here logs, validates or allocates between a deadline and its write.
"""

from __future__ import annotations

import select
import signal
import time
from collections import deque
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from uuid import uuid4

import numpy as np
import structlog
from pydantic import BaseModel

from hw_drivers.base import DaqBackend, DaqError
from hw_drivers.fused import fused_arguments, sim_tick, warm_up_fused
from hw_drivers.spin_tick import T_DONE, T_WAKE, new_times, spin_tick, warm_up_spin_tick
from protocol import codec
from protocol.constants import GUARD_MIN_TICKS, N_SENSORS
from protocol.errors import ErrorCode, ProtocolError
from protocol.messages import (
    Rejected,
    ResultMessage,
)
from protocol.rig import RigConfig
from rt_loop.daemon.companion import CompanionProcess, start_companion
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.jobs import Job, job_from_frame, prepare
from rt_loop.daemon.link import Link, LinkClosedError
from rt_loop.daemon.outcome import BaselineRef, ResultContext, build_result
from rt_loop.daemon.realtime import (
    RealtimeReport,
    apply_realtime,
    collect_between_evaluations,
    default_cpu,
    drop_realtime,
    freeze_gc,
)
from rt_loop.daemon.recorder import write_trace
from rt_loop.daemon.requests import RequestHandlers
from rt_loop.daemon.server import LoopServer
from rt_loop.daemon.spool import Spool
from rt_loop.daemon.states import LoopState, check_transition
from rt_loop.daemon.timing import Histogram, sleep_until, wait_until
from rt_loop.law import kernel
from rt_loop.law import layout as L
from rt_loop.law.compile import OFF_LAW
from rt_loop.law.replay import replay_tick, warm_up_replay
from sim_plant.layout import D_M, D_V3

log = structlog.get_logger("rt_loop")

_HOUSEKEEPING_TICKS = 100
Notifier = Callable[[str], Any]


def _no_notify(_: str) -> None:
    return None


class LoopDaemon(RequestHandlers):
    """The ``lgpc loop`` process: construct, ``start()`` (DAQ, socket, warm-up, READY), ``run()``."""

    def __init__(
        self,
        config: LoopConfig,
        rig: RigConfig,
        daq: DaqBackend,
        *,
        serve: bool = True,
        notify: Notifier = _no_notify,
        watchdog_s: float | None = None,
    ) -> None:
        self.config = config
        self.rig = rig
        self.daq = daq
        self.notify = notify
        self.rate_hz = rig.sample_rate_hz
        self.period_ns = round(1e9 / self.rate_hz)
        self.margin_ns = int(config.sleep_margin_us * 1000)
        self.handle_slack_ns = int(config.handle_slack_us * 1000)
        self.serve = serve
        self.server: LoopServer | None = None
        self.link: Link | None = None
        self.companion: CompanionProcess | None = None
        self.companion_lost = False
        self._enqueued_seq = 0
        self._mirror_dirty = True
        self._lease_client: str | None = None
        self._front_stats: dict[str, list[float]] = {}
        self.outbox: list[tuple[bytes, BaseModel | bytes]] = []
        self.loop_id = uuid4().hex[:12]
        self.spool = Spool(config.spool_dir)
        self.kstate = kernel.new_state()
        self.volts = np.zeros(max(daq.n_analog, N_SENSORS), dtype=np.float64)
        self.u = np.zeros(L.NL, dtype=np.uint8)
        self.cp_view = self.kstate.f[L.F_CP : L.F_CP + L.NS]
        self.line_view = self.kstate.i[L.I_LINE : L.I_LINE + L.NL]
        aux_start = len(rig.sensors) + (1 if rig.q.pitot is not None else 0)
        self.aux_view = self.volts[aux_start : aux_start + len(rig.auxiliary)]
        self.p0_index = rig.auxiliary_index("reservoir_pressure")
        self._p0 = (0, 1.0, 0.0, 0.0)
        if self.p0_index is not None and config.rest_p0_recovered is not None:
            p0_channel = next(a for a in rig.auxiliary if a.role == "reservoir_pressure")
            self._p0 = (self.p0_index, p0_channel.gain_per_v, p0_channel.offset_v, config.rest_p0_recovered)
        self.clock = "hardware" if daq.hardware_timed else ("software" if config.paced else "unpaced")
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
        self.phase: str | None = None
        self.queue: deque[Job] = deque()
        self.current: Job | None = None
        self.finished: Job | None = None
        self.baseline: BaselineRef | None = None
        self._last_baseline_reasons: list[str] = []
        self.invalid_in_row = 0
        self.fault_reason: str | None = None
        self.shutting_down = False
        # what the tick runs
        self.law_i = OFF_LAW.law_i
        self.law_f = OFF_LAW.law_f
        self.replay_cmds: np.ndarray | None = None
        self.replay_n = 1
        self.in_window = False
        self.trace_buf: Any = None
        self.unforced_buf: Any = None
        self.rest_watch = False
        self.job_k = 0
        self.k = -1
        self.t0_ns = 0
        self.phase_left = 1 << 62
        self.valves_off_k = 0
        # timing
        self.win_lateness = Histogram()
        self.win_compute = Histogram()
        self.run_lateness = Histogram()
        self.run_compute = Histogram()
        self.all_windows_lateness = Histogram()
        self.all_windows_compute = Histogram()
        self.all_windows_missed = 0
        self.chore_ns = Histogram()
        self.missed_total = 0
        self.daq_errors_total = 0
        self.ticks_run = 0
        self._missed_at_last_second = 0
        self._started_ns = time.perf_counter_ns()
        # housekeeping
        self._stop_signal: int | None = None
        self._log_queue: list[dict[str, Any]] = []
        self._chores_due = False
        self._next_housekeeping = 0
        self._local_holder: bytes | None = None
        self._resend: deque[str] = deque()
        self._next_resend_ns = 0
        self._next_heartbeat_ns = 0
        self._next_second_ns = 0
        self._watchdog_period_ns = int(min(1.0, watchdog_s / 2 if watchdog_s else 1.0) * 1e9)
        self._next_watchdog_ns = 0
        self._missed_at_last_ping = 0
        self.sim_diag = getattr(daq, "diag", None) if hasattr(daq, "plant_config") else None
        self.fused = fused_arguments(daq, self.volts) if config.fused_sim else None
        self._m_sum = 0.0
        self._v3_sum = 0.0
        self._handlers: dict[str, Callable[[bytes, Any], None]] = {
            "hello": self._on_hello,
            "evaluate": self._on_evaluate,
            "baseline": self._on_baseline,
            "status": self._on_status,
            "abort": self._on_abort,
            "ack": self._on_ack,
            "heartbeat": self._on_heartbeat,
            "reset": self._on_reset,
            "bye": self._on_bye,
        }
        self.handle_ns = Histogram()
        self.handle_ns_by_type: dict[str, Histogram] = {}

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Probe the codec, compile the kernels, open the DAQ (valves OFF), bind, set up RT, then READY."""
        codec.probe()
        kernel.warm_up()
        warm_up_replay()
        if self.fused is not None:
            warm_up_fused(self.fused)
            warm_up_spin_tick(self.fused)
        for pending in self.spool.pending():
            self._check_spooled(*pending)
        rt_wanted = self.config.realtime and self.clock != "unpaced"
        cpu = self.config.cpu if self.config.cpu is not None else default_cpu()
        if self.serve and self.config.companion:
            self.companion = start_companion(
                self.config, self.rig, self.loop_id, self.rate_hz, self.clock, cpu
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
        if self.serve and self.link is None:
            self.server = LoopServer(
                self.config.endpoint,
                max_message_bytes=self.config.max_message_bytes,
                curve_secret_key_file=self.config.curve_secret_key_file,
                io_thread_priority=max(1, self.config.rt_priority - 10) if rt_wanted else None,
                io_thread_cpu=cpu if rt_wanted else None,
            )
        self.realtime = apply_realtime(
            enabled=rt_wanted,
            priority=self.config.rt_priority,
            cpu=cpu,
            mlock=self.config.mlock,
            timer_slack_ns=self.config.timer_slack_ns,
        )
        if self.link is not None:
            self._publish_state()
        log.info(
            "loop_ready",
            endpoint=self.endpoint,
            daq=self.config.daq,
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            realtime_missing=self.realtime.missing,
            unacked=len(self.spool),
            loop_id=self.loop_id,
            companion_pid=self.companion.pid if self.companion is not None else None,
        )
        if self.config.freeze_gc and self.clock != "unpaced":
            freeze_gc(self.realtime)
        if self.config.ready_file is not None:
            tmp = self.config.ready_file.with_name(self.config.ready_file.name + ".tmp")
            tmp.write_text(self.endpoint + "\n")
            tmp.replace(self.config.ready_file)
        self.notify("READY=1")
        self.t0_ns = time.perf_counter_ns() + self.period_ns
        self.k = -1

    @property
    def endpoint(self) -> str:
        """The bound endpoint (the real port when the configured one was ``*``)."""
        if self.companion is not None:
            return self.companion.endpoint
        return self.server.endpoint if self.server is not None else ""

    def install_signal_handlers(self) -> None:
        """SIGINT/SIGTERM only set a flag; the loop stops at the next tick boundary."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self._stop_signal = signum

    def request_stop(self) -> None:
        """Stop at the next tick (what the signal handlers do)."""
        self._stop_signal = signal.SIGTERM

    def run(self, max_ticks: int | None = None) -> None:
        """Tick until a stop is requested (or ``max_ticks`` more ticks); valves OFF on any exception."""
        try:
            self._loop(max_ticks)
        except BaseException:
            self.daq.safe_state()
            log.exception("loop_crashed", tick=self.k, state=self.state.value)
            raise

    def shutdown(self) -> None:
        """Refuse new work, valves OFF, stop the DAQ, flush results and traces, close the socket."""
        self.shutting_down = True
        self.notify("STOPPING=1")
        self.daq.safe_state()
        if self.link is not None:
            self._publish_state()
        self.kstate.i[L.I_LINE : L.I_LINE + L.NL] = 0
        drop_realtime(self.realtime)
        latched = getattr(self.daq, "latched_lines", None)
        log.info(
            "loop_stopping",
            signal=self._stop_signal,
            state=self.state.value,
            tick=self.k,
            daq_lines=None if latched is None else [int(v) for v in latched],
        )
        try:
            self.daq.close()
        except DaqError as exc:
            log.error("daq_close_failed", error=str(exc))
        if self.finished is not None:
            self._finalise()
        self._flush_logs()
        if self.server is not None:
            self.server.close()
            self.server = None
        if self.companion is not None:
            if self.link is not None and not self.link.peer_gone:
                self._publish_state()
            self.companion.stop()
            self.companion = None
        log.info("loop_stopped", unacked=len(self.spool), ticks=self.ticks_run, missed=self.missed_total)

    # ------------------------------------------------------------------ the tick

    def _loop(self, max_ticks: int | None) -> None:
        daq = self.daq
        sf = self.kstate.f
        si = self.kstate.i
        volts = self.volts
        u = self.u
        tick = kernel.tick
        rtick = replay_tick
        period = self.period_ns
        margin = self.margin_ns
        clock = self.clock
        software = clock == "software"
        hardware = clock == "hardware"
        software_or_hw = software or hardware
        pc = time.perf_counter_ns
        run_lat = self.run_lateness
        run_comp = self.run_compute
        cp_view = self.cp_view
        aux_view = self.aux_view
        server: LoopServer | Link | None = self.server if self.server is not None else self.link
        slack = self.handle_slack_ns
        sim_diag = self.sim_diag
        fused = self.fused
        fused_tick: Any = sim_tick
        spin_fused: Any = spin_tick
        fa: tuple[Any, ...] = fused if fused is not None else ()
        times = new_times()
        stop_at = None if max_ticks is None else self.ticks_run + max_ticks
        if hardware:
            anchor_ns = pc()
            anchor_k = self.k + 1
        while self._stop_signal is None and (stop_at is None or self.ticks_run < stop_at):
            k = self.k + 1
            self.k = k
            in_numba = software and fused is not None and self.replay_cmds is None
            if in_numba:
                # sleep here, spin and tick inside one numba call: no Python between the wake and the write
                deadline = self.t0_ns + k * period
                if server is None:
                    sleep_until(deadline, margin)
                else:
                    self._sleep_serving(deadline, server, spin=False)
                spin_fused(
                    *fa, self.law_i, self.law_f, sf, si, self.job_k, self.in_window, u, deadline, times
                )
                wake = int(times[T_WAKE])
            elif software:
                deadline = self.t0_ns + k * period
                wake = (
                    wait_until(deadline, margin) if server is None else self._sleep_serving(deadline, server)
                )
            elif not hardware:
                if (
                    server is not None
                    and self.state in (LoopState.IDLE, LoopState.FAULT)
                    and not server.readable()
                ):
                    server.wait_readable(1)
                wake = pc()
                deadline = wake
            if not in_numba and fused is not None and self.replay_cmds is None:
                fused_tick(*fused, self.law_i, self.law_f, sf, si, self.job_k, self.in_window, u)
            elif not in_numba:
                try:
                    daq.read_into(volts)
                except DaqError:
                    volts.fill(np.nan)
                    self._daq_read_error()
                if hardware:
                    wake = pc()
                    deadline = anchor_ns + (k - anchor_k) * period
                    if wake < deadline:
                        anchor_ns = wake
                        anchor_k = k
                        deadline = wake
                if self.replay_cmds is None:
                    tick(self.law_i, self.law_f, sf, si, volts, self.job_k, self.in_window, u)
                else:
                    rtick(
                        self.law_i,
                        sf,
                        si,
                        volts,
                        self.replay_cmds,
                        self.job_k % self.replay_n,
                        self.in_window,
                        u,
                    )
                try:
                    daq.write(u)
                except DaqError as exc:
                    self._enter_fault(f"DAQ write failed: {exc}")
            done = int(times[T_DONE]) if in_numba else pc()
            self.ticks_run += 1
            lateness = wake - deadline
            compute = done - wake
            missed = software_or_hw and done > deadline + period
            run_lat.record(lateness)
            run_comp.record(compute)
            if missed:
                self.missed_total += 1
            if self.in_window:
                self.win_lateness.record(lateness)
                self.win_compute.record(compute)
                if missed and self.current is not None:
                    self.current.window_missed += 1
                if sim_diag is not None:
                    self._m_sum += sim_diag[D_M]
                    self._v3_sum += sim_diag[D_V3]
            trace = self.trace_buf
            if trace is not None:
                trace.record(cp_view, u, lateness * 1e-3, aux_view)
            unforced = self.unforced_buf
            if unforced is not None:
                unforced.record(cp_view, u, 0.0, aux_view)
                if unforced.full:
                    self.unforced_buf = None
            self.job_k += 1
            self.phase_left -= 1
            if self.rest_watch and self._p0_recovered():
                self.phase_left = 0
            if self.phase_left <= 0:
                self._phase_end()
            if (
                server is not None
                and server.readable()
                and (not software or deadline + period - pc() > slack)
            ):
                self._service_one(server)
            if self.ticks_run >= self._next_housekeeping or self._chores_due:
                if not software or deadline + period - pc() > slack:
                    self._housekeeping(pc())
                    self._next_housekeeping = self.ticks_run + _HOUSEKEEPING_TICKS
                else:
                    self._next_housekeeping = self.ticks_run + 1
            if (
                self._mirror_dirty
                and self.link is not None
                and (not software or deadline + period - pc() > slack)
            ):
                self._publish_state()

    def _sleep_serving(self, deadline_ns: int, server: LoopServer | Link, spin: bool = True) -> int:
        """Sleep-then-spin to the deadline, handling messages that arrive while there is time for them.

        The sleep is a select() on the socket's descriptor, so a request is handled within tens of
        microseconds instead of at the end of the next tick; only with ``handle_slack_us`` plus the
        sleep margin left before the deadline. ``spin=False`` returns at the margin (``spin_tick``
        spins the rest itself).
        """
        pc = time.perf_counter_ns
        margin = self.margin_ns
        budget = self.handle_slack_ns + margin
        fd = [server.fd]
        while True:
            now = pc()
            remaining = deadline_ns - now - margin
            if remaining <= 0:
                break
            if server.readable():
                if deadline_ns - now > budget:
                    self._service_one(server)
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
        job = self.current
        if job is not None and job.started:
            job.daq_errors += 1
            if job.daq_errors > self.config.fault_daq_errors:
                self._enter_fault(f"{job.daq_errors} DAQ read errors during {job.eval_id}")

    # ------------------------------------------------------------------ state machine

    def _transition(self, target: LoopState, reason: str) -> None:
        check_transition(self.state, target)
        self._mirror_dirty = True
        self._log_queue.append(
            {
                "event": "transition",
                "from_state": self.state.value,
                "to_state": target.value,
                "reason": reason,
                "tick": self.k,
            }
        )
        self.state = target

    def _run_off(self) -> None:
        self.law_i = OFF_LAW.law_i
        self.law_f = OFF_LAW.law_f
        self.replay_cmds = None
        self.replay_n = 1
        self.in_window = False
        self.trace_buf = None
        self.unforced_buf = None

    def _begin_rest(self, reason: str) -> None:
        """Pick the next job and rest before it (the rest shrinks by the time valves were already OFF)."""
        self.current = self.queue.popleft()
        self.phase = "rest"
        rest_ticks = round(self.config.effective_rest_s * self.rate_hz)
        already = self.k - self.valves_off_k
        self.phase_left = max(GUARD_MIN_TICKS, rest_ticks - already)
        self.rest_watch = self.p0_index is not None and self.config.rest_p0_recovered is not None
        self._chores_due = True
        self._transition(LoopState.REST, reason)

    def _idle(self, reason: str) -> None:
        self.current = None
        self.phase = None
        self.phase_left = 1 << 62
        self.rest_watch = False
        self._transition(LoopState.IDLE, reason)

    def _phase_end(self) -> None:
        state = self.state
        if state is LoopState.REST:
            job = self.current
            if job is None or not job.prepared or self.finished is not None:
                self.phase_left = 1
                return
            self._start_job(job)
        elif state in (LoopState.BASELINE, LoopState.EVALUATING):
            if self.phase == "settle":
                self._start_window()
            else:
                self._end_window()
        else:
            self.phase_left = 1 << 62

    def _start_job(self, job: Job) -> None:
        self.rest_watch = False
        self._update_q()
        job.q_pa = self.q_pa
        job.rest_s = (self.k - self.valves_off_k) / self.rate_hz
        job.started_utc = datetime.now(UTC)
        job.started = True
        self.law_i = job.compiled.law_i
        self.law_f = job.compiled.law_f
        if job.replay is not None:
            self.replay_cmds = job.replay
            self.replay_n = int(job.replay.shape[0])
        self.trace_buf = job.trace
        self.job_k = 0
        self.phase = "settle"
        self._transition(LoopState.BASELINE if job.kind == "baseline" else LoopState.EVALUATING, job.eval_id)
        self.phase_left = job.settle_ticks
        if job.settle_ticks == 0:
            self._start_window()

    def _start_window(self) -> None:
        job = self.current
        assert job is not None
        kernel.reset_accumulators(self.kstate)
        self.win_lateness.reset()
        self.win_compute.reset()
        self._m_sum = 0.0
        self._v3_sum = 0.0
        job.window_missed = 0
        job.first_sample_index = self.k + 1
        job.late_samples_start = self.daq.late_samples
        self.unforced_buf = job.unforced
        self.in_window = True
        self.phase = "window"
        self.phase_left = job.window_ticks

    def _end_window(self) -> None:
        job = self.current
        assert job is not None
        self._run_off()
        self.valves_off_k = self.k
        self.finished = job
        self._chores_due = True
        job.late_samples = self.daq.late_samples - job.late_samples_start
        if self.queue:
            self._begin_rest(f"{job.eval_id} done")
        else:
            self._idle(f"{job.eval_id} done")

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
        if job is not None and self.phase == "window" and self.finished is None:
            job.late_samples = self.daq.late_samples - job.late_samples_start
            job.notes.append(f"fault: {reason}")
            self.finished = job
            self._chores_due = True
        elif job is not None:
            self._reject_dropped(job, ErrorCode.FAULT, f"the loop entered FAULT: {reason}")
        self._run_off()
        self.valves_off_k = self.k
        self.fault_reason = reason
        for queued in self.queue:
            self._reject_dropped(queued, ErrorCode.FAULT, f"the loop entered FAULT: {reason}")
        self.queue.clear()
        self.current = None
        self.phase = None
        self.rest_watch = False
        self.phase_left = 1 << 62
        self._transition(LoopState.FAULT, reason)

    def _reject_dropped(self, job: Job, code: ErrorCode, message: str) -> None:
        holder = self._holder()
        if holder is not None:
            self._send(holder, Rejected(id=job.request_id, code=code, message=message, eval_id=job.eval_id))

    def _holder(self) -> bytes | None:
        """Socket identity of the lease holder (without a socket: the last ``hello`` sender)."""
        if self.server is None:
            return self._local_holder
        lease = self.server.lease
        return lease.identity if lease is not None else None

    # ------------------------------------------------------------------ results

    def _finalise(self) -> None:
        """Build, trace, spool and send the finished job's result (valves are OFF by now)."""
        job = self.finished
        self.finished = None
        if job is None:
            return
        stats = kernel.window_stats(self.kstate)
        if stats.window_ticks == 0:
            return
        if stats.q_window_pa is not None:  # Pitot q averaged over the window; mean Cp already on it
            job.q_pa = stats.q_window_pa
        self.all_windows_lateness.merge(self.win_lateness)
        self.all_windows_compute.merge(self.win_compute)
        self.all_windows_missed += job.window_missed
        result_id = uuid4().hex[:16]
        trace_ref = None
        if job.trace is not None:
            trace_ref = str(self._write_trace(job, result_id))
        context = ResultContext(
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            max_missed_per_window=self.config.max_missed_per_window,
            rate_hz=self.rate_hz,
            calibration_hash=self.rig.calibration_hash(),
            daq=self.config.daq,
            seed=self.config.sim_seed if self.config.daq == "sim" else None,
            baseline=self.baseline,
        )
        result, unforced = build_result(
            job, stats, context, self.win_lateness, self.win_compute, trace_ref=trace_ref
        )
        diagnostics = self._diagnostics(result.j, stats.window_ticks)
        if diagnostics:
            result = result.model_copy(update={"diagnostics": diagnostics})
        message = ResultMessage(
            id=job.request_id, result_id=result_id, eval_id=job.eval_id, result=result, unforced_cp=unforced
        )
        payload = codec.encode(message)
        spooled = self.spool.put(result_id, payload)
        if job.kind == "baseline":
            self._last_baseline_reasons = list(result.invalid_reasons)
            if result.valid:
                self.baseline = BaselineRef(result_id=result_id, mean_cp=result.mean_cp)
        bad_signals = stats.nonfinite_ticks or stats.saturated_ticks or job.daq_errors or job.late_samples
        self.invalid_in_row = self.invalid_in_row + 1 if bad_signals else 0
        self._log_queue.append(
            {
                "event": "result",
                "eval_id": job.eval_id,
                "result_id": result_id,
                "kind": job.kind,
                "j": result.j,
                "valid": result.valid,
                "reasons": result.invalid_reasons,
                "missed": result.timing.missed_deadlines,
                "lateness_p999_us": result.timing.lateness_p999_us,
            }
        )
        self._mirror_dirty = True
        if self.link is not None:
            self.link.send("result", result_id=result_id, path=str(spooled))
        else:
            holder = self._holder()
            if holder is not None:
                self._send(holder, payload)
        if self.state is not LoopState.FAULT:
            if job.window_missed > self.config.fault_missed_per_window:
                self._enter_fault(
                    f"{job.window_missed} missed deadlines in the window of {job.eval_id} "
                    f"(fault_missed_per_window = {self.config.fault_missed_per_window})"
                )
            elif self.invalid_in_row >= self.config.fault_invalid_in_row:
                self._enter_fault(
                    f"{self.invalid_in_row} results in a row with bad sensor or DAQ data "
                    f"(last: {result.invalid_reasons})"
                )
        collect_between_evaluations()

    def _diagnostics(self, j: float | None, window_ticks: int) -> dict[str, float]:
        """Plant energetics of the window (C_mu, drag coefficient, ...) with the simulated DAQ."""
        if self.sim_diag is None or window_ticks == 0:
            return {}
        from sim_plant.energetics import energetics

        plant_config = self.daq.plant_config  # type: ignore[attr-defined]
        m = self._m_sum / window_ticks
        v3 = self._v3_sum / window_ticks
        return energetics(plant_config, 1.0 if j is None else j, m, v3)

    def _write_trace(self, job: Job, result_id: str) -> Path:
        assert job.trace is not None
        aux = self.rig.auxiliary
        path = self.config.trace_dir / f"{job.eval_id}-{result_id}.h5"
        return write_trace(
            path,
            job.trace,
            aux_names=[a.name for a in aux],
            aux_gain=[a.gain_per_v for a in aux],
            aux_offset_v=[a.offset_v for a in aux],
            aux_units=[a.unit for a in aux],
            attrs={
                "eval_id": job.eval_id,
                "result_id": result_id,
                "kind": job.kind,
                "law_hash": job.law_hash,
                "sample_rate_hz": self.rate_hz,
                "settle_samples": job.settle_ticks,
                "window_start": job.settle_ticks,
                "window_samples": job.window_ticks,
                "first_sample_index": job.first_sample_index - job.settle_ticks,
                "calibration_hash": self.rig.calibration_hash(),
                "q_pa": job.q_pa,
                "started_utc": job.started_utc.isoformat() if job.started_utc else "",
            },
        )

    def _check_spooled(self, result_id: str, payload: bytes) -> None:
        try:
            codec.decode_reply(payload)
        except ProtocolError as exc:
            moved = self.spool.quarantine(result_id)
            log.error("spool_unreadable", result_id=result_id, error=str(exc), moved_to=str(moved))

    # ------------------------------------------------------------------ housekeeping

    def _housekeeping(self, now_ns: int) -> None:
        server = self.server
        config = self.config
        link = self.link
        if link is not None:
            link.flush()
            if link.peer_gone and not link.readable() and not self.companion_lost:
                self._companion_gone()
        if server is not None:
            self._serve_lease(server, now_ns)
        if self.finished is not None:
            if not self.line_view.any():
                start = time.perf_counter_ns()
                self._finalise()
                self.chore_ns.record(time.perf_counter_ns() - start)
            return
        job = self.current
        if self.state is LoopState.REST and job is not None and not job.prepared:
            start = time.perf_counter_ns()
            prepare(job, len(self.rig.auxiliary))
            self.chore_ns.record(time.perf_counter_ns() - start)
            return
        self._chores_due = False
        if self._pitot_index() is not None:
            self._sample_pitot()
        holder = self._holder()
        if holder is not None and link is None:
            if not self._resend and now_ns >= self._next_resend_ns:
                self._resend.extend(self.spool.ids())
                self._next_resend_ns = now_ns + int(config.resend_interval_s * 1e9)
            budget = 8 if self.state in (LoopState.IDLE, LoopState.FAULT) else 1
            while self._resend and budget:
                entry = self.spool.get(self._resend.popleft())
                if entry is not None:
                    self._send(holder, entry)
                    budget -= 1
        if now_ns >= self._next_watchdog_ns:
            self._watchdog(now_ns)
        if now_ns >= self._next_second_ns:
            self._each_second(now_ns)
        elif self._log_queue:
            self._flush_logs()

    # ------------------------------------------------------------------ the companion's link

    def _service_one(self, server: LoopServer | Link) -> None:
        if not isinstance(server, Link):
            super()._service_one(server)
            return
        start = time.perf_counter_ns()
        try:
            frame = server.receive()
        except LinkClosedError:
            if not self.companion_lost:
                self._companion_gone()
            return
        if frame is None:
            return
        kind = self._apply_frame(frame)
        self._record_handling(kind, time.perf_counter_ns() - start)

    def _apply_frame(self, frame: dict[str, Any]) -> str:
        """Act on one frame from the companion; returns what it was (for the handling histograms)."""
        kind = frame["kind"]
        if kind == "enqueue":
            self._apply_enqueue(frame["seq"], frame["job"])
            return "enqueue"
        if kind == "forward":
            if frame["front_stats"]:
                self._front_stats = frame["front_stats"]
            return self.handle_payload(frame["identity"], frame["payload"])
        if kind == "acked":
            self.spool.forget(frame["result_id"])
            return "acked"
        if kind == "lease":
            client_id = frame["client_id"]
            if client_id is None:
                self._lease_lapsed(frame["reason"])
            else:
                self._lease_client = client_id
                self._local_holder = b""
                self._mirror_dirty = True
                self._log_queue.append({"event": "lease_taken", "client_id": client_id})
            return "lease"
        self._log_queue.append({"event": "link_frame_unknown", "frame_kind": kind})
        return "unknown"

    def _apply_enqueue(self, seq: int, packed: dict[str, Any]) -> None:
        """Queue a job the companion accepted (or reject it if the loop stopped or faulted meanwhile)."""
        job = job_from_frame(packed)
        self._enqueued_seq = seq
        self._mirror_dirty = True
        if self.shutting_down:
            self._reject_dropped(job, ErrorCode.SHUTTING_DOWN, "the loop is stopping")
        elif self.state is LoopState.FAULT:
            self._reject_dropped(
                job, ErrorCode.FAULT, f"the loop is in FAULT ({self.fault_reason}); send reset"
            )
        else:
            self._enqueue(job)

    def _publish_state(self) -> None:
        """Send the companion what admission and ``welcome`` read: state, queue, baseline, clock."""
        assert self.link is not None
        self._mirror_dirty = False
        job = self.current
        self.link.send(
            "state",
            state=self.state.value,
            phase=self.phase,
            fault_reason=self.fault_reason,
            shutting_down=self.shutting_down,
            clock=self.clock,
            q_pa=self.q_pa,
            realtime_granted=self.realtime.granted,
            realtime_missing=list(self.realtime.missing),
            enqueued_seq=self._enqueued_seq,
            current=None if job is None else [job.eval_id, job.kind],
            queued=[[queued.eval_id, queued.kind] for queued in self.queue],
            baseline_id=self.baseline.result_id if self.baseline is not None else None,
            baseline_reasons=list(self._last_baseline_reasons),
        )

    def _companion_gone(self) -> None:
        """No one can reach the loop any more: stop (valves OFF, results kept in the spool)."""
        self.companion_lost = True
        log.error("companion_lost", detail="the companion process exited; the loop stops", tick=self.k)
        self.request_stop()

    def _watchdog(self, now_ns: int) -> None:
        """WATCHDOG=1 only while the last period missed few deadlines (and not in FAULT)."""
        self._next_watchdog_ns = now_ns + self._watchdog_period_ns
        missed = self.missed_total - self._missed_at_last_ping
        self._missed_at_last_ping = self.missed_total
        allowed = self.config.watchdog_missed_per_s * self._watchdog_period_ns / 1e9
        if missed <= allowed and self.state is not LoopState.FAULT:
            self.notify("WATCHDOG=1")

    def _each_second(self, now_ns: int) -> None:
        self._next_second_ns = now_ns + 1_000_000_000
        missed = self.missed_total - self._missed_at_last_second
        self._missed_at_last_second = self.missed_total
        self._flush_logs()
        log.info(
            "loop_tick_stats",
            state=self.state.value,
            tick=self.k,
            missed_last_s=missed,
            missed_total=self.missed_total,
            lateness_max_us=self.run_lateness.max_us,
            compute_max_us=self.run_compute.max_us,
            daq_errors=self.daq_errors_total,
            unacked=len(self.spool),
        )

    def _flush_logs(self) -> None:
        entries, self._log_queue = self._log_queue, []
        for entry in entries:
            event = entry.pop("event")
            log.info(event, **entry)

    def _pitot_index(self) -> int | None:
        return len(self.rig.sensors) if self.rig.q.pitot is not None else None

    def _sample_pitot(self) -> None:
        """Pitot volts every housekeeping (50 ms), averaged over about a second; the first one calibrates."""
        index = self._pitot_index()
        assert index is not None
        value = float(self.volts[index])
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


__all__ = ["LoopDaemon"]
