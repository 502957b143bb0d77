"""The benchmark report: RL against PID (and the model-based baselines) on the same plants.

The only package that imports both ``baselines`` and ``agents``. ``python -m report`` writes
``reports/benchmark.{md,json}`` and the figures. Modules, each importing only those before it:
``scenarios`` (the plants, references and loads), ``registry`` (``{name: Entry}`` and
:func:`load_controller`), ``verdict``, ``write`` (markdown, figures, staged writes), ``cache`` (cached
rows as JSON text), ``run`` (the rollouts, the cache keys, :func:`report.run.run`,
:func:`report.run.report_for_agent` and :func:`report.run.verify_cache`), ``__main__`` (the CLI)
and ``evaluate`` (a quick evidence table).
"""

from report.registry import REGISTRY, load_controller
from report.run import report_for_agent

__all__ = ["REGISTRY", "load_controller", "report_for_agent"]
