"""PID baselines for HydroSpeed: the paper's controllers, a tuned cascade, the tuner and the paper figures.

``baselines`` is a repo-level package (run from the checkout, not installed with the wheel), so
that its generic name cannot shadow OpenAI's ``baselines`` distribution in site-packages; the
controller protocol and the metrics it relies on are installed with ``hydro_gym``
(:mod:`hydro_gym.controllers`, :mod:`hydro_gym.metrics`).
"""

from __future__ import annotations

from baselines.pid import PID, CascadeGains, CascadePID

__all__ = ["PID", "CascadePID", "CascadeGains"]
