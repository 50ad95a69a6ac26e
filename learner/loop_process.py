"""Start and stop a local ``lgpc loop`` process (simulated DAQ) for the demo, tests and benchmarks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from learner.errors import EvaluatorError


class LoopProcess:
    """A ``python -m rt_loop loop --daq sim`` child; by default on a free loopback port."""

    def __init__(
        self,
        workdir: str | Path,
        *,
        unpaced: bool = True,
        extra: list[str] | None = None,
        endpoint: str = "tcp://127.0.0.1:*",
        ready_timeout_s: float = 120.0,
    ) -> None:
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        ready = self.workdir / "ready"
        ready.unlink(missing_ok=True)
        self.log_path = self.workdir / "loop.log"
        command = [sys.executable, "-m", "rt_loop", "loop", "--daq", "sim", "--no-realtime"]
        command += ["--endpoint", endpoint, "--ready-file", str(ready)]
        command += ["--spool-dir", str(self.workdir / "spool"), "--trace-dir", str(self.workdir / "traces")]
        command += (["--unpaced"] if unpaced else []) + list(extra or [])
        self._log = self.log_path.open("ab")
        self.process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + ready_timeout_s
        while not (ready.is_file() and ready.read_text().strip()):
            if self.process.poll() is not None:
                self._log.close()
                raise EvaluatorError(
                    f"the loop process exited with status {self.process.returncode} before it was ready:\n"
                    + self.log_tail()
                )
            if time.monotonic() > deadline:
                self.stop()
                raise EvaluatorError(
                    f"the loop process was not ready within {ready_timeout_s:g} s:\n{self.log_tail()}"
                )
            time.sleep(0.05)
        self.endpoint = ready.read_text().strip()

    def log_tail(self, lines: int = 20) -> str:
        """The last lines the loop wrote."""
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGTERM (the loop drives its valves OFF and exits); SIGKILL after ``timeout_s``."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout_s)
        if not self._log.closed:
            self._log.close()
        return int(self.process.returncode)

    def kill(self) -> None:
        """SIGKILL the loop (a loop that disappears)."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.wait(30.0)
        if not self._log.closed:
            self._log.close()
