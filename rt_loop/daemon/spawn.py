"""Where the companion runs: a process the loop forks, a thread of the loop's process, or pumped by hand.

``start_companion`` returns a handle the tick thread keeps (``CompanionHandle``): the loop's end
of the link, the bound endpoint, how the companion ended. The forked companion ignores
SIGINT/SIGTERM (signals are the loop's business), dies with the loop (``PR_SET_PDEATHSIG``) and
takes real-time setup only when the loop does.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import select
import signal
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import structlog
import zmq

from protocol.rig import RigConfig
from rt_loop.daemon.companion import READY_TIMEOUT_S, Companion, CompanionError
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.frames import ToCompanion
from rt_loop.daemon.link import Link, LinkClosedError, link_pair
from rt_loop.daemon.ring import SampleRing

log = structlog.get_logger("rt_loop")

_PR_SET_PDEATHSIG = 1


def _child_setup(config: LoopConfig, loop_cpu: int | None, realtime: bool) -> None:
    """Signals are the loop's business; die with the loop; run beside it, a little below its priority.

    ``realtime`` is what the loop asks for itself (paced clocks with ``realtime``): an unpaced
    loop takes no real-time setup, and neither does its companion.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    libc_name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(libc_name or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if not realtime:
        return
    try:
        cpus = set(os.sched_getaffinity(0))
        others = cpus - {loop_cpu} if loop_cpu is not None else cpus
        if others:
            os.sched_setaffinity(0, others)
        priority = max(1, config.rt_priority - 20)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        pass


class CompanionHandle(Protocol):
    """What the tick thread holds of its companion, wherever it runs."""

    link: Link
    endpoint: str
    pid: int | None

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str: ...
    def stop(self, timeout_s: float = 3.0) -> None: ...
    def exit_description(self) -> str: ...


def _wait_ready(link: Link, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            frame = link.receive()
        except LinkClosedError:
            raise CompanionError("the companion process exited before binding its socket") from None
        if frame is None:
            select.select([link.fd], [], [], 0.05)
            continue
        if isinstance(frame, bytes):
            raise CompanionError(f"a {len(frame)}-byte binary frame came before the companion was ready")
        if frame["kind"] == ToCompanion.READY:
            return str(frame["endpoint"])
        if frame["kind"] == ToCompanion.FAILED:
            raise CompanionError(frame["message"])
    raise CompanionError(f"the companion did not bind within {timeout_s} s")


@dataclass
class CompanionProcess:
    """The loop's handle on its forked companion: the link, the pid and the bound endpoint."""

    pid: int | None
    link: Link
    endpoint: str = ""
    _status: int | None = None

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str:
        """Block until the companion reports its bound endpoint; CompanionError with its reason if not."""
        self.endpoint = _wait_ready(self.link, timeout_s)
        return self.endpoint

    def _reap(self, block: bool) -> int | None:
        if self._status is None and self.pid is not None:
            with contextlib.suppress(ChildProcessError):
                pid, status = os.waitpid(self.pid, 0 if block else os.WNOHANG)
                if pid:
                    self._status = status
        return self._status

    def exit_description(self) -> str:
        """How the companion ended, in words (waits a moment for it to be reaped)."""
        deadline = time.monotonic() + 1.0
        status = self._reap(False)
        while status is None and time.monotonic() < deadline:
            time.sleep(0.01)
            status = self._reap(False)
        if status is None:
            return "closed the link but is still running"
        if os.WIFSIGNALED(status):
            return f"was killed by {signal.Signals(os.WTERMSIG(status)).name}"
        return f"exited with status {os.waitstatus_to_exitcode(status)}"

    def stop(self, timeout_s: float = 3.0) -> None:
        """Close the link (the companion then finishes its results and exits); kill it after ``timeout_s``."""
        self.link.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._reap(False) is not None:
                return
            time.sleep(0.01)
        if self.pid is not None and self._status is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            self._reap(True)


def _run_child(companion: Companion, link: Link, loop_cpu: int | None) -> int:
    config = companion.config
    _child_setup(config, loop_cpu, realtime=config.realtime and companion.clock != "unpaced")
    try:
        endpoint = companion.bind()
    except (zmq.ZMQError, ValueError, OSError) as exc:
        link.send(ToCompanion.FAILED.value, message=f"cannot bind {config.endpoint}: {exc}")
        link.close()
        return 1
    link.send(ToCompanion.READY.value, endpoint=endpoint)
    companion.serve()
    link.close()
    return 0


class CompanionThread:
    """The companion serving its socket on a thread of this process (tests that want one process)."""

    def __init__(self, companion: Companion, link: Link) -> None:
        self.companion = companion
        self.link = link
        self.pid: int | None = None
        self.endpoint = companion.bind()
        self.failure: BaseException | None = None
        self.thread = threading.Thread(target=self._serve, name="lgpc-companion", daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        try:
            self.companion.serve()
        except BaseException as exc:
            self.failure = exc
            log.exception("companion_crashed")
        finally:
            self.companion.to_loop.close()

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str:
        """Bound already (in the constructor)."""
        return self.endpoint

    def exit_description(self) -> str:
        """How the thread ended."""
        return f"thread failed: {self.failure!r}" if self.failure is not None else "thread ended"

    def stop(self, timeout_s: float = 3.0) -> None:
        """Close the link; the companion finishes its results and the thread ends."""
        self.link.close()
        self.thread.join(timeout_s)


class ManualCompanion:
    """The companion without a socket or thread: the caller runs ``pump()`` (in-process tests)."""

    def __init__(self, companion: Companion, link: Link) -> None:
        self.companion = companion
        self.link = link
        self.pid: int | None = None
        self.endpoint = ""

    def pump(self) -> None:
        """One pass of the companion (frames, ring, results, housekeeping)."""
        with contextlib.suppress(LinkClosedError):
            self.companion.pump()

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str:
        """Nothing to wait for."""
        return ""

    def exit_description(self) -> str:
        """A manual companion ends only when its link closes."""
        return "closed the link"

    def stop(self, timeout_s: float = 3.0) -> None:
        """Close the tick thread's end; the companion reads what is left and finishes its results."""
        self.link.close()
        self.companion.finish()
        self.companion.to_loop.close()


def start_companion(
    where: str,
    config: LoopConfig,
    rig: RigConfig,
    ring: SampleRing,
    identity: tuple[str, int, str],
    loop_cpu: int | None,
) -> CompanionHandle:
    """Start the companion ``where``: process (forked before threads or real-time setup), thread, manual."""
    (loop_read, loop_write), (child_read, child_write) = link_pair()
    if where == "process":
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                os.close(loop_read)
                os.close(loop_write)
                link = Link(child_read, child_write)
                code = _run_child(Companion(config, rig, link, ring, identity), link, loop_cpu)
            except BaseException:
                log.exception("companion_crashed")
            finally:
                os._exit(code)
        os.close(child_read)
        os.close(child_write)
        return CompanionProcess(pid, Link(loop_read, loop_write))
    child = Link(child_read, child_write)
    loop_link = Link(loop_read, loop_write)
    companion = Companion(config, rig, child, ring, identity)
    if where == "thread":
        return CompanionThread(companion, loop_link)
    return ManualCompanion(companion, loop_link)


__all__ = [
    "CompanionHandle",
    "CompanionProcess",
    "CompanionThread",
    "ManualCompanion",
    "start_companion",
]
