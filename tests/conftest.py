"""Settings every test shares: Hypothesis without its clock-based checks."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

# Hypothesis fails an example slower than 200 ms (``deadline``) and a strategy slow to draw
# (``too_slow``): both are timing, and a loaded 2-core machine trips them. Every property test
# gets these defaults; a test's own ``@settings`` overrides only what it names.
settings.register_profile("gnpn", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("gnpn")
