"""The one evaluator interface: submit many evaluation tasks, collect results, acknowledge them.

Every back end (in-process batch, process pool, Dask, loop client) runs the same tasks;
a task's seed comes from (campaign seed, evaluation index), never from worker state, so
the same campaign gives the same results through every batch back end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from learner.traces import TraceBlob
from protocol.law import LawSpec
from protocol.results import EvaluationResult

TaskKind = Literal["law", "baseline"]


@dataclass(frozen=True)
class Timeline:
    """Rest (valves OFF), settle (not in J), window; a baseline averages its own window."""

    settle_s: float
    window_s: float
    rest_s: float
    baseline_window_s: float


@dataclass(frozen=True)
class BaselineRef:
    """The unforced mean Cp a law's J is divided by (batch back ends; a loop uses its own)."""

    mean_cp: float
    baseline_id: str


@dataclass(frozen=True)
class EvaluationTask:
    """One evaluation the campaign asks for; ``index`` is its place in the campaign, 0, 1, 2, ..."""

    index: int
    kind: TaskKind
    seed: int
    timeline: Timeline
    law: LawSpec | None = None
    baseline: BaselineRef | None = None
    short_trace_samples: int = 0
    full_trace: bool = False
    trace_compression: int = 1
    plant_overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind == "law" and self.law is None:
            raise ValueError(f"task {self.index}: a law evaluation needs a law")


@dataclass(frozen=True)
class Companion:
    """A result made beside a task's own (a baseline measured on another loop, or a loop's re-baseline)."""

    source: str
    result: EvaluationResult
    result_id: str | None = None
    """The loop's id of this result: the store keeps each one once, however often it is delivered."""


@dataclass(frozen=True)
class Completed:
    """A finished task: its result and the traces it kept (already compressed)."""

    index: int
    result: EvaluationResult
    short_trace: TraceBlob | None = None
    full_trace: TraceBlob | None = None
    source: str = ""
    companions: tuple[Companion, ...] = ()
    """Results made for the same task elsewhere (a baseline measured on every loop)."""
    result_id: str | None = None
    """The loop's id of the result (None from batch back ends, whose results are keyed by index only)."""


class Evaluator(Protocol):
    """What the campaign needs of a back end."""

    description: str
    durable: bool
    """True when results cannot be made again (a rig): the store syncs every commit to disk."""

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        """Attach to one campaign before its first task (a loop checks its rig can run the laws)."""
        ...

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks; they run in any order, spread over whatever workers or loops exist."""
        ...

    def collect(self, timeout_s: float) -> list[Completed]:
        """Results finished since the last call (waits up to ``timeout_s`` for at least one)."""
        ...

    def acknowledge(self, indices: Sequence[int]) -> None:
        """Tell the back end these results are committed to the store (a loop may drop its copy)."""
        ...

    def pending(self) -> int:
        """Tasks submitted and not yet collected."""
        ...

    def close(self) -> None:
        """Release workers or connections (valves OFF on a loop)."""
        ...


@runtime_checkable
class KeepsResults(Protocol):
    """A back end that keeps results until they are acknowledged (a loop's spool)."""

    def finish(self) -> None:
        """The campaign ended: drop every result of it still kept (nobody will claim them)."""
        ...


def task_seed(campaign_seed: int, index: int) -> int:
    """The seed of evaluation ``index``: a 63-bit integer from (campaign seed, index) only."""
    state = np.random.SeedSequence([campaign_seed & 0xFFFFFFFFFFFFFFFF, index]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)
