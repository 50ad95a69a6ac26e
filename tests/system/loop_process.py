"""Start ``python -m rt_loop loop --daq sim`` as a separate process for system tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from protocol.law import LawSpec

PERIODIC = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
"""H(h7 + h7): St_H 6.6 (333 Hz) at 33 % duty."""

FEEDBACK = LawSpec(
    instructions=[(3, 3, 6, 12), (12, 12, 6, 12), (12, 13, 1, 12)],
    constants=[0.1],
    inputs=[f"s'{i}" for i in range(1, 13)],
)
"""The paper's H(tanh(tanh(s'4)) - 0.1) over inputs s'1..s'12."""

NAN_HOLD = LawSpec(instructions=[(0, 0, 3, 1), (1, 0, 2, 1)], inputs=["h7"])
"""(h7 / h7) h7: 0/0 = NaN where h7 = 0, so the line holds its request there."""

GUARDED = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h9"])
"""H(2 h9): requests ON for one sample in four; the 1 ms guard stretches it to two."""


@dataclass
class LoopProcess:
    """A running loop: its endpoint, process and log file."""

    endpoint: str
    process: subprocess.Popen[bytes]
    log_path: Path
    spool_dir: Path

    def log(self) -> str:
        """Everything the loop printed so far."""
        return self.log_path.read_text()

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 15.0) -> int:
        """Send ``sig`` and wait for the exit status (kill after ``timeout_s``)."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                return self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
                raise
        return int(self.process.returncode)


@contextmanager
def loop_process(tmp_path: Path, *args: str, ready_timeout_s: float = 90.0) -> Iterator[LoopProcess]:
    """Start a simulated loop with fast test settings plus ``args``; stop it afterwards."""
    ready = tmp_path / "loop.ready"
    log_path = tmp_path / "loop.log"
    spool = tmp_path / "spool"
    ready.unlink(missing_ok=True)
    command = [
        sys.executable,
        "-m",
        "rt_loop",
        "loop",
        "--daq",
        "sim",
        "--no-realtime",
        "--endpoint",
        "tcp://127.0.0.1:*",
        "--ready-file",
        str(ready),
        "--rest-s",
        "0",
        "--min-baseline-window-s",
        "0.5",
        "--spool-dir",
        str(spool),
        "--trace-dir",
        str(tmp_path / "traces"),
        # a paced loop without SCHED_FIFO on a shared test machine misses deadlines; no test here
        # checks the missed-deadline FAULT (the unit tests do), so it must not end a test's campaign
        "--set",
        "fault_missed_per_window=1000000000",
        *args,
    ]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with open(log_path, "wb") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    loop = LoopProcess("", process, log_path, spool)
    try:
        deadline = time.monotonic() + ready_timeout_s
        while not ready.exists():
            if process.poll() is not None:
                raise AssertionError(f"loop exited with {process.returncode} before ready:\n{loop.log()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"loop not ready within {ready_timeout_s} s:\n{loop.log()}")
            time.sleep(0.02)
        loop.endpoint = ready.read_text().strip()
        yield loop
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(5)
