"""The benchmark report: RL against PID (and the model-based baselines) on the same plants.

The only package that imports both ``baselines`` and ``agents``. ``python -m report`` writes
``reports/benchmark.{md,json}`` and the figures.
"""
