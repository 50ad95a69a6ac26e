"""Dask distributed evaluator (the optional extra ``lgpc[dask]``): a LocalCluster or a scheduler.

Workers are warmed once (``Client.run``) and tasks travel in chunks; a chunk whose
worker is lost is rescheduled by Dask, and its result is the same (the seed is in the task).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from learner.errors import EvaluatorError
from learner.evaluators.base import Completed, EvaluationTask
from learner.evaluators.batch_worker import run_tasks, warm_up
from learner.evaluators.pool import chunked


class DaskEvaluator:
    """Runs batch tasks on a Dask cluster: ``address="local"`` starts a LocalCluster."""

    durable = False

    def __init__(
        self,
        address: str = "local",
        workers: int | None = None,
        max_chunk: int = 8,
        connect_timeout_s: float = 30.0,
    ) -> None:
        try:
            distributed: Any = importlib.import_module("distributed")
        except ImportError:
            raise EvaluatorError(
                "--dask needs the optional extra: pip install 'lgpc[dask]' (dask and distributed)"
            ) from None
        self._cluster: Any = None
        try:
            if address == "local":
                n = workers or 2
                self._cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=40,
                )
                self._client = distributed.Client(self._cluster, timeout="60s")
                where = f"local cluster of {n}"
            else:
                self._client = distributed.Client(address, timeout=f"{connect_timeout_s}s")
                where = address
        except (OSError, TimeoutError) as exc:
            if self._cluster is not None:
                self._cluster.close()
            raise EvaluatorError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        self._client.run(warm_up)
        self.workers = max(1, len(self._client.scheduler_info(n_workers=-1).get("workers", {})))
        self.description = f"dask ({where}, {self.workers} workers, simulated plant, unpaced)"
        self._max_chunk = max_chunk
        self._futures: list[Any] = []
        self._pending = 0

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        """Batch evaluations need nothing of the campaign beyond its tasks."""

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks in chunks over the cluster's workers."""
        for chunk in chunked(tasks, self.workers, self._max_chunk):
            self._futures.append(self._client.submit(run_tasks, chunk, pure=False))
            self._pending += len(chunk)

    def collect(self, timeout_s: float) -> list[Completed]:
        """Results of every chunk finished within ``timeout_s``."""
        wait: Any = importlib.import_module("distributed").wait
        if not self._futures:
            return []
        try:
            done, _ = wait(self._futures, timeout=timeout_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        results: list[Completed] = []
        for future in list(done):
            self._futures.remove(future)
            try:
                chunk = future.result()
            except Exception as exc:
                raise EvaluatorError(f"a Dask task failed: {exc}; the campaign can be resumed") from None
            self._pending -= len(chunk)
            results.extend(chunk)
        return results

    def acknowledge(self, indices: Sequence[int]) -> None:
        """Nothing to release: results are returned, not kept, by the workers."""

    def pending(self) -> int:
        """Tasks submitted and not yet collected."""
        return self._pending

    def close(self) -> None:
        """Close the client (and the local cluster, if this evaluator started it)."""
        for future in self._futures:
            future.cancel()
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
