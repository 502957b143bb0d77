"""``python -m report``: regenerate reports/benchmark.{md,json} and the figures."""

from report.benchmark import main

if __name__ == "__main__":
    raise SystemExit(main())
