"""Loop benchmark: the machine's timing floor, then the paced 2 kHz loop on the simulated plant.

Run: python bench/loop.py --seconds S

1. floor: an empty sleep-then-spin loop of S seconds on the loop's CPU (SCHED_FIFO if granted),
   timing one small Python operation (unpacking an ``enqueue`` frame) after every 200th wake:
   what this machine charges for the rare work the tick thread does once per evaluation
   (``floor_reference_op_*``; ``tick_thread_longest_op_over_floor_reference_max_ratio``);
2. loop: ``python -m rt_loop loop --daq sim`` paced at 2 kHz for S seconds, evaluating the
   30-instruction law (a) back to back (queue kept two deep), each ``evaluate`` timed to its
   ``accepted`` and followed by a ``heartbeat`` round trip (the same path with next to no
   handling); then, for S more seconds behind one long-running evaluation, ``evaluate`` ->
   ``accepted`` of queued evaluations (aborted after) after seeded idle gaps, interleaved with
   the same pattern against a bare ZeroMQ ROUTER echo process placed and prioritised like the
   companion (``echo_rtt_*``: this VM's floor for any such round trip); the loop's own
   histograms (every tick, every state; read before the accept phase) come back in ``status``,
   with the longest operation of the tick thread besides the tick (``tick_thread_longest_op_us``);
3. the same loop run again with a second process polling ``status`` at 200/s
   (``status_poll_*``), against the window misses of run 2 (``no_poll_missed_per_1e6_ticks``).
A busy process pinned to the other CPU loads the machine during both phases, so the floor and
the loop see the same conditions. Prints ``figure: value`` lines.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np
import zmq

from bench._laws import law_a
from learner.client import LoopClient
from protocol import codec
from protocol.law import LawSpec
from protocol.messages import Abort, Evaluate, HeartbeatRequest
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.jobs import evaluate_job
from rt_loop.daemon.queued import pack_enqueue, unpack_enqueue
from rt_loop.daemon.realtime import apply_realtime, default_cpu, drop_realtime
from rt_loop.daemon.timing import run_floor, sleep_until, wait_until
from rt_loop.law.compile import compile_law

PERIOD_NS = 500_000
REFERENCE_EVERY = 200
"""The floor times unpacking an ``enqueue`` frame of law (a) after every 200th wake (0.1 s)."""
MARGIN_NS = 100_000
LOAD = "import os, sys\nos.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True:\n    pass\n"
STATUS_POLLER = """
import sys, time, zmq
from protocol import codec
from protocol.messages import StatusRequest
context = zmq.Context()
socket = context.socket(zmq.DEALER)
socket.setsockopt(zmq.LINGER, 0)
socket.connect(sys.argv[1])
payload = codec.encode(StatusRequest(id="poll"))
period = 1.0 / float(sys.argv[2])
next_at = time.monotonic()
while True:
    socket.send(payload)
    if socket.poll(1000):
        socket.recv()
    next_at += period
    time.sleep(max(0.0, next_at - time.monotonic()))
"""
ECHO_SERVER = """
import os, sys, zmq
cpus, priority, io_priority = {int(c) for c in sys.argv[1].split(",")}, int(sys.argv[2]), int(sys.argv[3])
os.sched_setaffinity(0, cpus)
fifo = 0
if priority > 0:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = 1
    except OSError:
        pass
context = zmq.Context()
if fifo:
    context.set(zmq.THREAD_SCHED_POLICY, os.SCHED_FIFO)
    context.set(zmq.THREAD_PRIORITY, io_priority)
socket = context.socket(zmq.ROUTER)
socket.setsockopt(zmq.LINGER, 0)
socket.setsockopt(zmq.ROUTER_MANDATORY, 1)
socket.bind("tcp://127.0.0.1:*")
print(socket.getsockopt_string(zmq.LAST_ENDPOINT), fifo, flush=True)
poller = zmq.Poller()
poller.register(socket, zmq.POLLIN)
while True:
    if poller.poll(20):
        while True:
            try:
                frames = socket.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            socket.send_multipart(frames, zmq.NOBLOCK)
"""
ACCEPT_GAP_MS = (2.0, 30.0)
"""Idle gaps before each accept (and echo) cycle of the accept phase: uniform, seeded."""


def _figure(name: str, value: float | int) -> None:
    print(f"{name}: {value:.3f}" if isinstance(value, float) else f"{name}: {value}", flush=True)


def _start_load(cpu: int | None) -> subprocess.Popen[bytes] | None:
    cpus = sorted(os.sched_getaffinity(0))
    others = [c for c in cpus if c != cpu]
    if not others:
        return None
    return subprocess.Popen([sys.executable, "-c", LOAD, str(others[0])])


def floor(seconds: float, cpu: int | None) -> dict[str, float]:
    """The empty clock loop, then the in-process handling figure, both as the loop would run."""
    report = apply_realtime(enabled=True, priority=80, cpu=cpu, mlock=False, timer_slack_ns=1)
    granted = report.granted
    try:
        body = pack_enqueue(
            0, evaluate_job(Evaluate(id=0, eval_id="reference", law=law_a()), LoopConfig(), 2000)
        )
        stats = run_floor(seconds, PERIOD_NS, MARGIN_NS, lambda: unpack_enqueue(body), REFERENCE_EVERY)
        handling_in_process()
        tick_path()
    finally:
        drop_realtime(report)
        os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    lateness = stats.lateness
    _figure("floor_ticks", stats.ticks)
    _figure("floor_sched_fifo", int(granted))
    _figure("floor_lateness_p50_us", lateness.quantile_us(0.5))
    _figure("floor_lateness_p99_us", lateness.quantile_us(0.99))
    _figure("floor_lateness_p999_us", lateness.quantile_us(0.999))
    _figure("floor_lateness_max_us", lateness.max_us)
    _figure("floor_missed_per_1e6_ticks", stats.missed * 1e6 / max(stats.ticks, 1))
    reference = stats.reference_op
    _figure("floor_reference_op_count", reference.count)
    _figure("floor_reference_op_p50_us", reference.quantile_us(0.5))
    _figure("floor_reference_op_p99_us", reference.quantile_us(0.99))
    _figure("floor_reference_op_max_us", reference.max_us)
    return {
        "floor_reference_op_max_us": reference.max_us,
        "floor_missed_per_1e6_ticks": stats.missed * 1e6 / max(stats.ticks, 1),
        "floor_lateness_max_us": lateness.max_us,
        "floor_lateness_p999_us": lateness.quantile_us(0.999),
    }


def _fused_setup() -> tuple[Any, Any, Any, np.ndarray]:
    """A fresh simulated plant (its ``PlantState``), law (a) compiled, a kernel state and the lines."""
    from hw_drivers.fused import fused_arguments
    from hw_drivers.sim_daq import SimulatedDaq
    from protocol.rig import RigConfig
    from rt_loop.law import kernel

    daq = SimulatedDaq(RigConfig.model_validate({}), seed=1)
    daq.start()
    arguments = fused_arguments(daq, np.zeros(16))
    assert arguments is not None
    return arguments, compile_law(law_a()), kernel.new_state(), np.zeros(4, dtype=np.uint8)


def tick_path(ticks: int = 20_000) -> None:
    """The fused tick (plant step + kernel + latch) alone: back to back, paced, then spin_tick paced."""
    from hw_drivers.fused import sim_tick, warm_up_fused

    arguments, law, state, u = _fused_setup()
    warm_up_fused(arguments)
    tick: Any = sim_tick
    p99: dict[str, float] = {}
    for paced in (False, True):
        times = np.empty(ticks)
        t0 = time.perf_counter_ns() + PERIOD_NS
        for k in range(ticks):
            if paced:
                wait_until(t0 + k * PERIOD_NS, MARGIN_NS)
            start = time.perf_counter_ns()
            tick(arguments, law.law_i, law.law_f, state.f, state.i, k, True, u)
            times[k] = (time.perf_counter_ns() - start) / 1000
        name = "paced" if paced else "back_to_back"
        p99[name] = float(np.percentile(times[100:], 99))
        _figure(f"fused_tick_{name}_p50_us", float(np.percentile(times[100:], 50)))
        _figure(f"fused_tick_{name}_p99_us", p99[name])
    spin_p99 = spin_tick_paced(ticks)
    _figure("spin_over_fused_paced_p99_ratio", spin_p99 / p99["paced"])


def spin_tick_paced(ticks: int) -> float:
    """``spin_tick`` paced: sleep to the margin before each deadline, spin and tick inside numba; its p99."""
    from hw_drivers.spin_tick import T_DONE, T_WAKE, new_times, spin_tick, warm_up_spin_tick

    arguments, law, state, u = _fused_setup()
    warm_up_spin_tick(arguments)
    out = new_times()
    spin: Any = spin_tick
    compute = np.empty(ticks)
    t0 = time.perf_counter_ns() + PERIOD_NS
    for k in range(ticks):
        deadline = t0 + k * PERIOD_NS
        sleep_until(deadline, MARGIN_NS)
        spin(arguments, law.law_i, law.law_f, state.f, state.i, k, True, u, deadline, out)
        compute[k] = (out[T_DONE] - out[T_WAKE]) / 1000
    p99 = float(np.percentile(compute[100:], 99))
    _figure("spin_tick_paced_p50_us", float(np.percentile(compute[100:], 50)))
    _figure("spin_tick_paced_p99_us", p99)
    return p99


def handling_in_process(repeats: int = 2000) -> None:
    """Decode + validate + compile of one ``evaluate`` of law (a), in this process (no loop)."""
    payload = codec.encode(Evaluate(id=1, eval_id="bench", law=law_a(), window_s=1.0))
    times = np.empty(repeats)
    for n in range(repeats):
        start = time.perf_counter_ns()
        request = codec.decode_request(payload, max_instructions=256)
        assert isinstance(request, Evaluate) and request.law is not None
        compile_law(request.law)
        times[n] = (time.perf_counter_ns() - start) / 1000
    _figure("decode_validate_compile_p50_us", float(np.percentile(times, 50)))
    _figure("decode_validate_compile_p99_us", float(np.percentile(times, 99)))


def _client_realtime(priority: int) -> bool:
    """SCHED_FIFO for this client (its ZeroMQ threads inherit it), so the busy process does not delay it.

    The round trip is meant to measure the loop; a client under the ordinary scheduler on the
    loaded CPU waits up to a scheduler slice (milliseconds) for each wake-up. 0: stay as is.
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return False
    return True


def _companion_priorities(settings: list[str] | None) -> tuple[int, int]:
    """The companion's SCHED_FIFO priorities (``rt_loop.daemon.spawn``, ``companion``): main, I/O thread."""
    loop_priority = 80
    for setting in settings or []:
        key, _, value = setting.partition("=")
        if key.strip() == "rt_priority":
            loop_priority = int(value)
    main = max(1, loop_priority - 20)
    return main, min(main + 1, max(loop_priority, main))


def start_echo(cpu: int | None, priorities: tuple[int, int]) -> tuple[subprocess.Popen[str], str, bool]:
    """A bare ROUTER echo process placed and prioritised like the companion (main and I/O thread)."""
    cpus = sorted(os.sched_getaffinity(0))
    others = [c for c in cpus if c != cpu] or cpus
    main, io = priorities
    process = subprocess.Popen(
        [sys.executable, "-c", ECHO_SERVER, ",".join(map(str, others)), str(main), str(io)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    line = process.stdout.readline().split()
    if len(line) != 2:
        process.kill()
        raise SystemExit(f"the echo server did not start (exit {process.wait()})")
    return process, line[0], line[1] == "1"


def _echo_round_trip(socket: zmq.Socket[Any], payload: bytes) -> float:
    """One DEALER -> ROUTER echo round trip of ``payload``, in ms."""
    start = time.perf_counter()
    socket.send(payload)
    if not socket.poll(5000):
        raise SystemExit("the echo server did not answer within 5 s")
    socket.recv()
    return (time.perf_counter() - start) * 1e3


def accept_phase(
    client: LoopClient, echo_endpoint: str, seconds: float, law: LawSpec
) -> dict[str, list[float]]:
    """Queued ``evaluate`` -> ``accepted`` (then heartbeat, abort) behind one long evaluation, after
    seeded idle gaps, each cycle followed by the same gap and the same three messages to the echo.
    """
    running = client.submit(law, window_s=min(seconds + 10.0, 600.0), settle_s=0.1)
    context: zmq.Context[Any] = zmq.Context()
    socket = context.socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(echo_endpoint)
    evaluate = codec.encode(Evaluate(id=1, eval_id="eval-000000000000", law=law, window_s=0.5, settle_s=0.1))
    heartbeat = codec.encode(HeartbeatRequest(id=2))
    abort = codec.encode(Abort(id=3, eval_id="eval-000000000000"))
    _echo_round_trip(socket, evaluate)
    rng = np.random.default_rng(10)
    samples: dict[str, list[float]] = {"accept": [], "heartbeat": [], "echo": [], "echo_heartbeat": []}
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            gap_s = float(rng.uniform(*ACCEPT_GAP_MS)) / 1e3
            time.sleep(gap_s)
            start = time.perf_counter()
            eval_id = client.submit(law, window_s=0.5, settle_s=0.1)
            samples["accept"].append((time.perf_counter() - start) * 1e3)
            start = time.perf_counter()
            client.heartbeat()
            samples["heartbeat"].append((time.perf_counter() - start) * 1e3)
            client.abort(eval_id)
            time.sleep(gap_s)
            samples["echo"].append(_echo_round_trip(socket, evaluate))
            samples["echo_heartbeat"].append(_echo_round_trip(socket, heartbeat))
            _echo_round_trip(socket, abort)
        client.abort(running)
    finally:
        socket.close(linger=0)
        context.term()
    return samples


def loop(
    seconds: float,
    cpu: int | None,
    workdir: Path,
    settings: list[str] | None = None,
    client_priority: int = 50,
    poll_status_hz: float = 0.0,
) -> dict[str, float]:
    """The paced loop with the simulated plant and law (a), kept busy for ``seconds``; its figures.

    With ``poll_status_hz`` a second process asks ``status`` that often during the run.
    """
    ready = workdir / "ready"
    command = [
        sys.executable,
        "-m",
        "rt_loop",
        "loop",
        "--daq",
        "sim",
        "--endpoint",
        "tcp://127.0.0.1:*",
        "--ready-file",
        str(ready),
        "--rest-s",
        "0",
        "--min-baseline-window-s",
        "1",
        "--spool-dir",
        str(workdir / "spool"),
        "--trace-dir",
        str(workdir / "traces"),
        "--log-level",
        "warning",
        "--set",
        "max_missed_per_window=1000000000",
        "--set",
        "fault_missed_per_window=1000000000",
    ]
    for setting in settings or []:
        command += ["--set", setting]
    if cpu is not None:
        command += ["--cpu", str(cpu)]
    with open(workdir / "loop.log", "wb") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    try:
        while not ready.exists():
            if process.poll() is not None:
                raise SystemExit(f"loop exited {process.returncode}: {(workdir / 'loop.log').read_text()}")
            time.sleep(0.05)
        client_fifo = _client_realtime(client_priority)
        endpoint = ready.read_text().strip()
        poller = None
        if poll_status_hz > 0:
            root = str(Path(__file__).resolve().parent.parent)
            poller = subprocess.Popen(
                [sys.executable, "-c", STATUS_POLLER, endpoint, str(poll_status_hz)],
                env=dict(os.environ, PYTHONPATH=root),
            )
        with LoopClient("bench", timeout_s=30) as client:
            client.connect(endpoint)
            client.hello()
            client.wait_result(client.baseline(window_s=1.0, settle_s=0.2), 60)
            law = law_a()
            rtt_ms: list[float] = []
            heartbeat_ms: list[float] = []
            results = []
            end = time.monotonic() + seconds
            pending: list[str] = []
            while time.monotonic() < end or pending:
                while len(pending) < 2 and time.monotonic() < end:
                    start = time.perf_counter()
                    pending.append(client.submit(law, window_s=0.5, settle_s=0.1))
                    rtt_ms.append((time.perf_counter() - start) * 1e3)
                    start = time.perf_counter()
                    client.heartbeat()
                    heartbeat_ms.append((time.perf_counter() - start) * 1e3)
                message = client.poll_result(30)
                if message is None:
                    raise SystemExit("no result within 30 s")
                pending.remove(message.eval_id)
                results.append(message.result)
                client.ack(message.result_id)
            status = handling = client.status()  # the loop's figures: the evaluations above only
            queued: dict[str, list[float]] = {}
            echo_fifo = False
            if poll_status_hz <= 0:
                echo, echo_endpoint, echo_fifo = start_echo(cpu, _companion_priorities(settings))
                try:
                    queued = accept_phase(client, echo_endpoint, seconds, law)
                finally:
                    echo.kill()
                    echo.wait()
                handling = client.status()  # the companion's handling figures: with the accept phase
            client.bye()
        if poller is not None:
            poller.kill()
            poller.wait()
    except Exception:
        print(f"loop exit status {process.poll()}; its log:", file=sys.stderr)
        print((workdir / "loop.log").read_text()[-4000:], file=sys.stderr)
        raise
    finally:
        process.terminate()
        process.wait(30)
    every, window = status.run_timing, status.window_timing
    assert every is not None and window is not None
    figures = {
        "window_missed_per_1e6_ticks": window.missed_deadlines * 1e6 / max(window.ticks, 1),
        "tick_thread_longest_op_us": status.tick_thread_longest_op_us,
        "all_ticks_missed_per_1e6_ticks": every.missed_deadlines * 1e6 / max(every.ticks, 1),
        "all_ticks_lateness_max_us": every.lateness_max_us,
    }
    if poll_status_hz > 0:
        _figure("status_poll_hz", poll_status_hz)
        _figure("status_poll_window_ticks", window.ticks)
        _figure("status_poll_missed_per_1e6_ticks", figures["window_missed_per_1e6_ticks"])
        _figure(
            "status_poll_all_ticks_missed_per_1e6_ticks", every.missed_deadlines * 1e6 / max(every.ticks, 1)
        )
        _figure("status_poll_tick_thread_longest_op_us", status.tick_thread_longest_op_us)
        _figure("status_poll_tick_thread_longest_op_cpu_us", status.tick_thread_longest_op_cpu_us)
        _figure("status_poll_handle_status_p99_us", status.handle_p99_us_by_type.get("status", 0.0))
        _figure("status_poll_count", status.handle_count_by_type.get("status", 0))
        return figures
    _figure("loop_ticks", every.ticks)
    _figure("window_ticks", window.ticks)
    _figure("evaluations", len(results))
    _figure("windows_with_missed_deadlines", sum(r.timing.missed_deadlines > 0 for r in results))
    # headline figures: the ticks of the evaluation windows (what every result reports)
    _figure("wake_lateness_p50_us", window.lateness_p50_us)
    _figure("wake_lateness_p99_us", window.lateness_p99_us)
    _figure("wake_lateness_p999_us", window.lateness_p999_us)
    _figure("wake_lateness_max_us", window.lateness_max_us)
    _figure("missed_per_1e6_ticks", window.missed_deadlines * 1e6 / max(window.ticks, 1))
    _figure("compute_p50_us", window.compute_p50_us)
    _figure("compute_p99_us", window.compute_p99_us)
    _figure("compute_max_us", window.compute_max_us)
    # every tick, including rest and idle, where results are spooled (fsync) with the valves OFF
    _figure("all_ticks_lateness_p999_us", every.lateness_p999_us)
    _figure("all_ticks_lateness_max_us", every.lateness_max_us)
    _figure("all_ticks_missed_per_1e6_ticks", every.missed_deadlines * 1e6 / max(every.ticks, 1))
    _figure("all_ticks_compute_p99_us", every.compute_p99_us)
    _figure("tick_thread_longest_op_us", status.tick_thread_longest_op_us)
    _figure("tick_thread_ops", status.tick_thread_ops)
    _figure("tick_thread_ops_over_100us", status.tick_thread_ops_over_100us)
    _figure("tick_thread_longest_op_cpu_us", status.tick_thread_longest_op_cpu_us)
    for kind, value in sorted(status.tick_thread_op_max_us.items()):
        _figure(f"tick_thread_op_{kind}_max_us", value)
    # building, tracing and spooling a result: now the companion's, not the tick thread's
    _figure("companion_chore_max_ms", status.chore_max_us / 1e3)
    # evaluate -> accepted: the back-to-back evaluations, then the queued ones of the accept phase
    accept_ms = rtt_ms + queued["accept"]
    accept_p99 = float(np.percentile(accept_ms, 99))
    _figure("accept_rtt_samples", len(accept_ms))
    _figure("accept_rtt_p50_ms", float(np.percentile(accept_ms, 50)))
    _figure("accept_rtt_ms", accept_p99)
    _figure("accept_rtt_max_ms", max(accept_ms))
    _figure("accept_rtt_back_to_back_p99_ms", float(np.percentile(rtt_ms, 99)))
    _figure("accept_rtt_queued_p50_ms", float(np.percentile(queued["accept"], 50)))
    _figure("accept_rtt_queued_p99_ms", float(np.percentile(queued["accept"], 99)))
    # the same path with next to no handling: what client, ZeroMQ and the wake-ups cost alone
    heartbeats = heartbeat_ms + queued["heartbeat"]
    heartbeat_p99 = float(np.percentile(heartbeats, 99))
    _figure("heartbeat_rtt_p50_ms", float(np.percentile(heartbeats, 50)))
    _figure("heartbeat_rtt_p99_ms", heartbeat_p99)
    _figure("accept_over_heartbeat_rtt_p99_ratio", accept_p99 / heartbeat_p99)
    # a bare ROUTER echo placed like the companion, interleaved with the accept phase: the floor
    echo_p99 = float(np.percentile(queued["echo"], 99))
    _figure("echo_sched_fifo", int(echo_fifo))
    _figure("echo_rtt_samples", len(queued["echo"]))
    _figure("echo_rtt_p50_ms", float(np.percentile(queued["echo"], 50)))
    _figure("echo_rtt_p99_ms", echo_p99)
    _figure("echo_heartbeat_rtt_p50_ms", float(np.percentile(queued["echo_heartbeat"], 50)))
    _figure("echo_heartbeat_rtt_p99_ms", float(np.percentile(queued["echo_heartbeat"], 99)))
    _figure("accept_over_echo_rtt_p99_ratio", accept_p99 / echo_p99)
    _figure("accept_queued_over_echo_rtt_p99_ratio", float(np.percentile(queued["accept"], 99)) / echo_p99)
    # the loop thread's own handling (with a companion: of its frames), what must fit a tick's slack
    _figure("handle_message_p99_us", handling.handle_p99_us)
    _figure("handle_message_max_us", handling.handle_max_us)
    # decode + validate + compile + admit + reply of an evaluate, where it runs (companion or loop)
    _figure("evaluate_handling_p99_us", handling.handle_p99_us_by_type.get("evaluate", 0.0))
    _figure("handle_evaluate_count", handling.handle_count_by_type.get("evaluate", 0))
    for kind, value in sorted(handling.handle_p99_us_by_type.items()):
        _figure(f"handle_{kind}_p50_us", handling.handle_p50_us_by_type[kind])
        _figure(f"handle_{kind}_p99_us", value)
    _figure("messages_handled", handling.messages_handled)
    _figure("sched_fifo", int(status.realtime_granted))
    _figure("client_sched_fifo", int(client_fifo))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each phase")
    parser.add_argument("--cpu", type=int, default=None, help="CPU of the loop (default: the last)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a LoopConfig key for the loop phase"
    )
    parser.add_argument(
        "--poll-status-hz",
        type=float,
        default=200.0,
        help="status polling rate of the third run's second client",
    )
    parser.add_argument(
        "--client-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority of the benchmark's client (0: ordinary scheduling)",
    )
    parser.add_argument(
        "--phases",
        default="floor,loop,poll",
        help="comma-separated phases to run (floor, loop, poll; loop is needed by the other two's ratios)",
    )
    args = parser.parse_args()
    phases = set(args.phases.split(","))
    cpu = args.cpu if args.cpu is not None else default_cpu()
    load = _start_load(cpu)
    try:
        _figure("seconds", args.seconds)
        _figure("cpu", -1 if cpu is None else cpu)
        _figure("load_process", int(load is not None))
        floor_figures = floor(args.seconds, cpu) if "floor" in phases else None
        if "loop" not in phases:
            return
        with tempfile.TemporaryDirectory(prefix="lgpc-bench-loop-") as workdir:
            plain = loop(args.seconds, cpu, Path(workdir), args.set, args.client_priority)
        if "poll" in phases:
            with tempfile.TemporaryDirectory(prefix="lgpc-bench-loop-poll-") as workdir:
                polled = loop(
                    args.seconds,
                    cpu,
                    Path(workdir),
                    args.set,
                    args.client_priority,
                    poll_status_hz=args.poll_status_hz,
                )
            _figure("no_poll_missed_per_1e6_ticks", plain["window_missed_per_1e6_ticks"])
            no_poll = max(plain["window_missed_per_1e6_ticks"], 1e-9)
            _figure("status_poll_over_no_poll_missed_ratio", polled["window_missed_per_1e6_ticks"] / no_poll)
        if floor_figures is not None:
            all_missed = plain["all_ticks_missed_per_1e6_ticks"]
            _figure(
                "all_ticks_over_floor_missed_ratio",
                all_missed / max(floor_figures["floor_missed_per_1e6_ticks"], 1e-9),
            )
            _figure(
                "all_ticks_over_floor_lateness_max_ratio",
                plain["all_ticks_lateness_max_us"] / max(floor_figures["floor_lateness_max_us"], 1e-9),
            )
            _figure(
                "tick_thread_longest_op_over_floor_reference_max_ratio",
                plain["tick_thread_longest_op_us"] / max(floor_figures["floor_reference_op_max_us"], 1e-9),
            )
    finally:
        if load is not None:
            load.kill()
            load.wait()


if __name__ == "__main__":
    main()
