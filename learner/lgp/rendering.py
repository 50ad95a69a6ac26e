"""Bounded rendering: sympy simplification in a worker process that is killed past a per-law budget.

sympy can spend minutes on one law (``trigsimp`` inside ``simplify``). ``BoundedRenderer``
sends each law to a spawned worker whose timer interrupts sympy at ``budget_s``; the law
is then shown in its exact form with rounded constants, flagged ``simplified=False`` with
the reason, and the worker takes the next law at once. A worker that does not answer
``KILL_GRACE_S`` after the budget is killed (and a new one started for the next law). No
caller waits on sympy longer than the budget (plus the grace) per law, plus the worker's
start once.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from dataclasses import dataclass
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any

from learner.lgp.expression import display_exact_expression
from protocol.law import LawSpec

DEFAULT_BUDGET_S = 1.0
"""Seconds of simplification allowed per law (``lgpc --render-budget-s`` or $LGPC_RENDER_BUDGET_S)."""
KILL_GRACE_S = 0.5
"""A worker that has not answered this long after the budget is killed (its timer could not fire)."""
WORKER_START_TIMEOUT_S = 120.0
"""How long a new worker may take to import sympy and say it is ready."""


def render_budget_s() -> float:
    """The configured budget: $LGPC_RENDER_BUDGET_S if set (seconds > 0), else DEFAULT_BUDGET_S."""
    text = os.environ.get("LGPC_RENDER_BUDGET_S")
    if text is None:
        return DEFAULT_BUDGET_S
    try:
        value = float(text)
    except ValueError:
        return DEFAULT_BUDGET_S
    return value if value > 0 else DEFAULT_BUDGET_S


@dataclass(frozen=True)
class Rendered:
    """A law's display text; ``simplified`` False when sympy was cut off or failed (``reason``)."""

    text: str
    simplified: bool
    reason: str | None = None


class _OverBudgetError(Exception):
    """Raised inside the worker by its timer when a law's simplification runs past the budget."""


def _over_budget(signum: int, frame: object) -> None:
    raise _OverBudgetError


def _serve(connection: Connection) -> None:
    """Worker: simplify each (law JSON, budget) it receives until the pipe closes.

    A timer (SIGALRM) interrupts sympy at the budget, so the worker stays alive and ready
    for the next law; the parent kills it only if it does not answer shortly after.
    """
    from learner.lgp.expression import simplified_expression, warm_sympy

    signal.signal(signal.SIGALRM, _over_budget)
    warm_sympy()
    connection.send(("ready", ""))
    while True:
        try:
            text, budget_s = connection.recv()
        except EOFError:
            return
        try:
            signal.setitimer(signal.ITIMER_REAL, budget_s)
            try:
                reply = ("ok", simplified_expression(LawSpec.model_validate_json(text)))
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        except _OverBudgetError:
            reply = ("timeout", "")
        except Exception as exc:  # any sympy failure: the caller shows the exact form
            reply = ("error", f"{type(exc).__name__}: {exc}")
        connection.send(reply)


class BoundedRenderer:
    """Simplified expressions within ``budget_s`` per law; close() (or ``with``) stops the worker."""

    def __init__(self, budget_s: float | None = None, serve: Any = None) -> None:
        self.budget_s = render_budget_s() if budget_s is None else float(budget_s)
        if not self.budget_s > 0:
            raise ValueError(f"render budget {self.budget_s!r} s: give a positive number of seconds")
        self._context = multiprocessing.get_context("spawn")
        self._serve = _serve if serve is None else serve
        self._process: Any = None
        self._connection: Connection | None = None
        self.cut_off: list[str] = []

    def simplified(self, law: LawSpec) -> Rendered:
        """The law simplified by sympy, or its exact form with rounded constants (and why)."""
        fallback = display_exact_expression(law)
        connection = self._worker()
        if connection is None:
            return Rendered(fallback, False, "the simplification worker did not start")
        over = Rendered(fallback, False, f"simplification exceeded the {self.budget_s:g} s budget")
        connection.send((law.model_dump_json(), self.budget_s))
        if not connection.poll(self.budget_s + KILL_GRACE_S):
            self._stop()  # stuck where the timer cannot reach (C code): kill it
            self.cut_off.append(law.content_hash())
            return over
        try:
            kind, text = connection.recv()
        except (EOFError, OSError):
            self._stop()
            return Rendered(fallback, False, "the simplification worker died")
        if kind == "timeout":
            self.cut_off.append(law.content_hash())
            return over
        if kind != "ok":
            return Rendered(fallback, False, f"sympy failed ({text})")
        return Rendered(str(text), True)

    def _worker(self) -> Connection | None:
        if self._connection is not None and self._process is not None and self._process.is_alive():
            return self._connection
        self._stop()
        mine, theirs = self._context.Pipe()
        process = self._context.Process(target=self._serve, args=(theirs,), name="lgpc-render", daemon=True)
        process.start()
        theirs.close()
        self._process, self._connection = process, mine
        if not mine.poll(WORKER_START_TIMEOUT_S):
            self._stop()
            return None
        try:
            mine.recv()
        except (EOFError, OSError):
            self._stop()
            return None
        return mine

    def _stop(self) -> None:
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self._process is not None:
            if self._process.is_alive():
                self._process.kill()
            self._process.join(5.0)
            self._process = None

    def close(self) -> None:
        """Stop the worker (idempotent)."""
        self._stop()

    def __enter__(self) -> BoundedRenderer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


_SHARED: list[BoundedRenderer] = []


def shared_renderer() -> BoundedRenderer:
    """One renderer for the process (stopped at exit), for callers that render one law at a time."""
    if not _SHARED:
        import atexit

        _SHARED.append(BoundedRenderer())
        atexit.register(_SHARED[0].close)
    return _SHARED[0]
