"""Closed loop with noise off on a ``vc_wc`` leader (v = 0.3 m/s, ω = 0.05 rad/s).

Followers start displaced from their Table 3.1 slots; each controller must bring the
RMS formation errors under tight bounds within a step bound, with dt = 0.1 s and the
P3AT's limits applied by ``scale_velocity`` and ``limit_acceleration``.
"""

from __future__ import annotations

import numpy as np
import pytest
from controller_sim import displaced_starts, rms, run

from controllers import (
    CONTROLLERS,
    ApproxLinearizationGains,
    BlendedHybrid,
    BlendedHybridGains,
    DynamicFL,
    DynamicFLGains,
    LyapunovGains,
    StaticFL,
    StaticFLGains,
    ThesisHybrid,
    ThesisHybridGains,
    pair_state,
)
from controllers.static_fl import offset_point
from formation_env.formations import TABLE3_1
from formation_env.geometry import formation_errors, slot_position
from formation_env.robot import P3AT, RobotConfig

STEPS = 600  # step bound: 60 s
SETTLED = slice(400, None)  # RMS window after the step bound's first 40 s
START = displaced_starts(np.zeros(3), TABLE3_1)


@pytest.mark.parametrize("name", [n for n in CONTROLLERS if n != "static_fl"])
def test_origin_converges_from_displaced_start(name: str) -> None:
    trace = run(CONTROLLERS[name](), START, TABLE3_1, steps=STEPS)
    assert np.isfinite(trace.errors).all()
    r = rms(trace.errors[SETTLED])  # (N, 3)
    assert np.max(r[:, 0]) < 1e-3, f"{name}: RMS e_d {r[:, 0]}"
    assert np.max(r[:, 1]) < 1e-3, f"{name}: RMS e_beta {r[:, 1]}"
    # and the start really was displaced
    assert np.max(np.abs(trace.errors[0, :, 0])) > 0.1


def test_static_fl_converges_offset_point_not_origin() -> None:
    o = StaticFLGains().offset
    trace = run(StaticFL(), START, TABLE3_1, steps=STEPS)
    lead = trace.leader[SETTLED][:, None, :].repeat(len(TABLE3_1), 1)
    at_offset = formation_errors(lead, offset_point(trace.followers[SETTLED], o), TABLE3_1)
    r = rms(at_offset)
    assert np.max(r[:, 0]) < 1e-3 and np.max(r[:, 1]) < 1e-3
    # the origin stays about o away from its slot (Sec. 1.2.3)
    gap = np.linalg.norm(trace.followers[-1, :, :2] - slot_position(lead[-1], TABLE3_1), axis=-1)
    np.testing.assert_allclose(gap, o, atol=0.03)
    assert np.min(rms(trace.errors[SETTLED])[:, 0] + rms(trace.errors[SETTLED])[:, 1]) > 0.02


def test_static_fl_origin_on_slot_moves_origin_onto_slot() -> None:
    trace = run(StaticFL(StaticFLGains(origin_on_slot=True)), START, TABLE3_1, steps=STEPS)
    r = rms(trace.errors[SETTLED])
    assert np.max(r[:, 0]) < 1e-3 and np.max(r[:, 1]) < 1e-3


@pytest.mark.parametrize("cls", [DynamicFL, ThesisHybrid, BlendedHybrid])
def test_dynamic_from_rest_has_no_nan_or_zero_division(cls) -> None:
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        trace = run(cls(), START, TABLE3_1, steps=STEPS, follower_v=0.0)
    assert np.isfinite(trace.commands).all()
    r = rms(trace.errors[SETTLED])
    assert np.max(r[:, 0]) < 1e-3 and np.max(r[:, 1]) < 1e-3


def test_dynamic_fl_reset_keeps_xi_off_the_singularity() -> None:
    ctrl = DynamicFL()
    state = pair_state([0.0, 0.0, 0.0], [0.0, 0.0], [-1.0, 0.0, 0.0], TABLE3_1[4])
    with np.errstate(divide="raise", invalid="raise"):
        for _ in range(50):
            v, w = ctrl(state, 0.1)
            assert abs(ctrl.xi) >= ctrl.gains.v_lower
            assert np.isfinite(v) and np.isfinite(w)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_commands_respect_p3at_limits(name: str) -> None:
    lim = P3AT
    trace = run(CONTROLLERS[name](), START, TABLE3_1, steps=300, follower_v=0.0)
    v, w = trace.applied[..., 0], trace.applied[..., 1]
    assert np.all(np.abs(v) <= lim.v_max + 1e-12) and np.all(np.abs(w) <= lim.w_max + 1e-12)
    assert np.all(np.abs(np.diff(v, axis=0)) <= lim.a_max * 0.1 + 1e-12)
    assert np.all(np.abs(np.diff(w, axis=0)) <= lim.alpha_max * 0.1 + 1e-12)
    assert np.all(np.abs(trace.commands[..., 0]) <= lim.v_max + 1e-12)


@pytest.mark.parametrize("cls", [DynamicFL, ThesisHybrid, BlendedHybrid])
def test_extended_controllers_emit_commands_inside_limits(cls) -> None:
    rng = np.random.default_rng(3)
    n = 200
    state = pair_state(
        rng.normal(0, 2, (n, 3)),
        rng.uniform(-0.5, 0.5, (n, 2)),
        rng.normal(0, 2, (n, 3)),
        TABLE3_1[rng.integers(0, 5, n)],
        follower_vel=rng.uniform(-0.6, 0.6, (n, 2)),
    )
    ctrl = cls()
    for _ in range(5):
        v, w = ctrl(state, 0.1)
        assert np.all(np.abs(v) <= P3AT.v_max + 1e-12)
        assert np.all(np.abs(w) <= P3AT.w_max + 1e-12)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_batched_equals_per_follower(name: str) -> None:
    rng = np.random.default_rng(7)
    B, N = 3, 5
    state = pair_state(
        rng.normal(0, 1, (B, N, 3)),
        np.tile([0.3, 0.05], (B, N, 1)) + rng.normal(0, 0.05, (B, N, 2)),
        rng.normal(0, 2, (B, N, 3)),
        np.broadcast_to(TABLE3_1, (B, N, 3)),
        leader_acc=rng.normal(0, 0.05, (B, N, 2)),
        follower_vel=rng.uniform(0, 0.4, (B, N, 2)),
    )
    batched = CONTROLLERS[name]()
    singles = [[CONTROLLERS[name]() for _ in range(N)] for _ in range(B)]
    for _ in range(3):
        v, w = batched(state, 0.1)
        for b in range(B):
            for i in range(N):
                one = type(state)(*(f[b, i] for f in state))
                vi, wi = singles[b][i](one, 0.1)
                np.testing.assert_allclose([v[b, i], w[b, i]], [vi, wi], rtol=0, atol=1e-12)


def test_blended_hybrid_beats_the_hard_switch_through_a_reversal() -> None:
    """Leader v = 0.25 cos(2πt/60): every follower passes through v = 0 twice a period."""

    def profile(t: float) -> tuple[float, float, float, float]:
        phase = 2 * np.pi * t / 60
        return 0.25 * np.cos(phase), 0.05, -0.25 * 2 * np.pi / 60 * np.sin(phase), 0.0

    start = displaced_starts(np.zeros(3), TABLE3_1, shift=0.0, turn=0.0)
    out = {}
    for cls in (ThesisHybrid, BlendedHybrid):
        tr = run(cls(), start, TABLE3_1, steps=1200, profile=profile, follower_v=0.25)
        dw = np.diff(tr.commands[..., 1], axis=0) / 0.1
        out[cls] = (rms(tr.errors[200:].reshape(-1, 3)), rms(dw.ravel()), np.abs(dw).max())
    (e_t, dw_t, jump_t), (e_b, dw_b, jump_b) = out[ThesisHybrid], out[BlendedHybrid]
    assert e_b[0] < 0.5 * e_t[0] and e_b[1] < 0.5 * e_t[1]
    assert dw_b < 0.2 * dw_t and jump_b < 0.2 * jump_t


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: StaticFLGains(offset=0.0), "StaticFLGains.offset"),
        (lambda: ApproxLinearizationGains(c1=1.5), "c1 must be in"),
        (lambda: LyapunovGains(k2_bar=-1.0), "k2_bar"),
        (lambda: DynamicFLGains(v_lower=0.0), "v_lower"),
        (lambda: ThesisHybridGains(v_threshold=0.001), "v_threshold"),
        (lambda: BlendedHybridGains(band_time=0.0), "band_time"),
        (lambda: DynamicFLGains(limits=RobotConfig(v_max=0.005)), "v_lower must be < limits.v_max"),
    ],
)
def test_bad_gains_raise_naming_the_parameter(factory, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        factory()


def test_bad_dt_and_shapes_raise() -> None:
    state = pair_state(np.zeros(3), [0.3, 0.0], [-1.0, 0.0, 0.0], TABLE3_1[4])
    with pytest.raises(ValueError, match="dt must be > 0"):
        DynamicFL()(state, 0.0)
    with pytest.raises(ValueError, match=r"leader_vel must have shape \(\.\.\., 2\)"):
        pair_state(np.zeros(3), [0.3], [-1.0, 0.0, 0.0], TABLE3_1[4])
