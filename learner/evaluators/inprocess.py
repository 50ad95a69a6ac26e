"""In-process batch evaluator: the simulated plant, unpaced, in the learner's own process."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from learner.evaluators.base import Completed, EvaluationTask
from learner.evaluators.batch_worker import run_task, warm_up


class InProcessEvaluator:
    """Runs tasks one after another when results are collected (``collect`` returns a few at a time)."""

    durable = False

    def __init__(self, batch_size: int = 16) -> None:
        self.description = "in-process batch (simulated plant, unpaced)"
        self._queue: deque[EvaluationTask] = deque()
        self._batch_size = max(1, batch_size)
        warm_up()

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        """Batch evaluations need nothing of the campaign beyond its tasks."""

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks (they run on the next ``collect``)."""
        self._queue.extend(tasks)

    def collect(self, timeout_s: float) -> list[Completed]:
        """Run up to ``batch_size`` queued tasks and return their results."""
        done: list[Completed] = []
        while self._queue and len(done) < self._batch_size:
            done.append(run_task(self._queue.popleft()))
        return done

    def acknowledge(self, indices: Sequence[int]) -> None:
        """Nothing to release: results live in this process."""

    def pending(self) -> int:
        """Tasks queued and not yet run."""
        return len(self._queue)

    def close(self) -> None:
        """Drop queued tasks."""
        self._queue.clear()
