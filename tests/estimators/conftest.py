"""Fixtures of the estimator tests."""

from __future__ import annotations

import pytest
from leader_scenario import simulate_vc_wc


@pytest.fixture(scope="session")
def vc_wc():
    """Eight seeded `vc_wc` runs of 160 steps (80 s)."""
    return simulate_vc_wc(steps=160, batch=8, seed=3)
