"""Local process pool: batch evaluations spread over N worker processes (spawn), warmed once.

Each worker loads the numba kernels once (from the JIT cache) before its first task;
tasks travel in chunks so that short evaluations do not pay one round trip each.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from learner.errors import EvaluatorError
from learner.evaluators.base import Completed, EvaluationTask
from learner.evaluators.batch_worker import run_tasks, warm_up


def _initialise_worker() -> None:
    """Runs once in each worker: single-threaded numerics, kernels compiled or loaded."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    warm_up()


def chunked(tasks: Sequence[EvaluationTask], workers: int, max_chunk: int) -> list[list[EvaluationTask]]:
    """Split tasks into about 2 chunks per worker, each at most ``max_chunk`` tasks."""
    if not tasks:
        return []
    size = max(1, min(max_chunk, -(-len(tasks) // (2 * workers))))
    return [list(tasks[i : i + size]) for i in range(0, len(tasks), size)]


class PoolEvaluator:
    """Runs batch tasks on a ``ProcessPoolExecutor`` with the spawn start method."""

    durable = False

    def __init__(self, workers: int, max_chunk: int = 8) -> None:
        if workers < 1:
            raise EvaluatorError(f"--workers {workers}: give at least 1 worker process")
        self.description = f"process pool ({workers} workers, simulated plant, unpaced)"
        self.workers = workers
        self._max_chunk = max_chunk
        context = multiprocessing.get_context("spawn")
        self._executor = ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_initialise_worker
        )
        warmups = [self._executor.submit(os.getpid) for _ in range(workers)]
        try:
            for future in warmups:
                future.result(timeout=300)
        except BrokenProcessPool as exc:
            raise EvaluatorError(f"the worker processes failed to start: {exc}") from None
        self._futures: set[Future[list[Completed]]] = set()
        self._pending = 0

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        """Batch evaluations need nothing of the campaign beyond its tasks."""

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks in chunks over the workers."""
        for chunk in chunked(tasks, self.workers, self._max_chunk):
            self._futures.add(self._executor.submit(run_tasks, chunk))
            self._pending += len(chunk)

    def collect(self, timeout_s: float) -> list[Completed]:
        """Results of every chunk finished within ``timeout_s``."""
        if not self._futures:
            return []
        done, _ = wait(self._futures, timeout=timeout_s, return_when=FIRST_COMPLETED)
        results: list[Completed] = []
        for future in done:
            self._futures.discard(future)
            try:
                chunk = future.result()
            except BrokenProcessPool as exc:
                raise EvaluatorError(f"a worker process died: {exc}; the campaign can be resumed") from None
            self._pending -= len(chunk)
            results.extend(chunk)
        return results

    def acknowledge(self, indices: Sequence[int]) -> None:
        """Nothing to release: results are returned, not kept, by the workers."""

    def pending(self) -> int:
        """Tasks submitted and not yet collected."""
        return self._pending

    def close(self) -> None:
        """Stop the workers (queued chunks are cancelled)."""
        for future in self._futures:
            future.cancel()
        self._executor.shutdown(wait=True, cancel_futures=True)
