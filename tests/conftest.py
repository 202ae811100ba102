"""Settings for every test tier.

Hypothesis runs without per-example deadlines (CI machines are shared and noisy: speed is
measured in bench/, never asserted in tests) and derandomised, so a run is reproducible.
"""

from __future__ import annotations

from hypothesis import HealthCheck, settings

settings.register_profile(
    "stc", deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("stc")
