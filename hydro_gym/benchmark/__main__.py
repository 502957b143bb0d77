"""``python -m hydro_gym.benchmark``: see :mod:`hydro_gym.benchmark.cli`."""

import sys

from hydro_gym.benchmark.cli import main

sys.exit(main())
