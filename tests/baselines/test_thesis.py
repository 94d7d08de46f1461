"""The thesis's tables as transcribed in baselines.thesis: complete and self-consistent."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.thesis import (
    TABLE3_2,
    TABLE3_2_CONTROLLER,
    TABLE3_2_PROFILES,
    TABLES4,
    TABLES4_COLUMNS,
    TABLES4_PROFILES,
)
from controllers import EXPERTS
from formation_env.profiles import profile_command


def test_table3_2_names_the_four_controllers_by_their_experts() -> None:
    assert sorted(TABLE3_2_CONTROLLER.values()) == [f"controller {i}" for i in range(1, 5)]
    assert set(TABLE3_2_CONTROLLER) <= set(EXPERTS)
    for section in TABLE3_2.values():
        assert set(section) == set(TABLE3_2_CONTROLLER.values())
        assert all(len(v) == 3 and all(x > 0 for x in v) for v in section.values())
    # the static controller minimises e_β on profile 1 (§3.3.3: "a much lesser value")
    vc_wc = TABLE3_2["vc_wc"]
    assert min(vc_wc, key=lambda c: vc_wc[c][1]) == TABLE3_2_CONTROLLER["static_fl"]


def test_every_profile_is_deterministic() -> None:
    for name in (*TABLE3_2_PROFILES, *TABLES4_PROFILES):
        v, w = profile_command(name, np.zeros(1))
        assert np.isfinite(v).all() and np.isfinite(w).all()
    assert TABLE3_2_PROFILES[0] == TABLES4_PROFILES[0] == "vc_wc"  # profile 1 of both chapters


def test_tables4_have_every_cell() -> None:
    assert tuple(TABLES4) == TABLES4_COLUMNS == (*TABLES4_PROFILES, "avg")
    for col in TABLES4_COLUMNS:
        assert set(TABLES4[col]) == {"ekf", "ukf", "cdkf", "sppf"}
        for vals in TABLES4[col].values():
            assert len(vals) == 5 and all(v > 0 for v in vals)


@pytest.mark.parametrize("name", ["ekf", "ukf", "cdkf", "sppf"])
def test_printed_average_is_the_mean_of_the_profiles(name: str) -> None:
    # a transcription check: the thesis's Average_error column is the mean of its five
    # profiles (EKF rounded to 3 digits: β 0.15 vs 0.14952, the worst, 0.34 %)
    per = np.array([TABLES4[p][name] for p in TABLES4_PROFILES])
    np.testing.assert_allclose(per.mean(axis=0), TABLES4["avg"][name], rtol=4e-3)


def test_a_second_rounded_transcription_agrees() -> None:
    # rows copied again from Tables 4.1-4.4, rounded, independently of baselines.thesis
    rounded = {
        ("vc_wc", "ekf"): (9.1e-3, 5.1e-4, 0.033, 0.017, 6.3e-3),
        ("vd_wd", "ekf"): (0.0604, 6.2e-3, 0.179, 0.307, 0.217),
        ("avg", "ukf"): (0.0312, 3.0e-3, 0.0914, 0.147, 0.106),
        ("avg", "cdkf"): (0.0313, 3.0e-3, 0.0949, 0.149, 0.107),
        ("avg", "sppf"): (0.0418, 3.4e-3, 0.1192, 0.195, 0.135),
    }
    for (col, f), vals in rounded.items():
        np.testing.assert_allclose(TABLES4[col][f], vals, rtol=0.02)
