"""The benchmark: every method on the same seeded test episodes, its metrics, statistics and report.

:mod:`.methods` names the methods and their checkpoints, :mod:`.runner` runs them chunked over processes
or a Ray cluster, :mod:`.metrics` scores each episode (:mod:`.stack_metrics` a deployment-stack episode),
:mod:`.stats` compares MeSA with each baseline on identical seeds, and :mod:`.report` regenerates ``docs/benchmark.md`` and its figures (``mesa-deploy eval``,
``mesa-deploy report``). See ``docs/benchmark.md`` and ``docs/metrics.md``.
"""

__all__ = [
    "cli",
    "cli_report",
    "figures",
    "methods",
    "metrics",
    "published",
    "report",
    "results",
    "runner",
    "stack_metrics",
    "stats",
    "tables",
]
