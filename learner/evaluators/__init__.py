"""Evaluator back ends behind one interface (``learner.evaluators.base.Evaluator``).

``inprocess.InProcessEvaluator``, ``pool.PoolEvaluator``, ``dask_cluster.DaskEvaluator`` and
``loop.LoopEvaluator``; import the one you need (each pulls in its own dependencies).
"""
