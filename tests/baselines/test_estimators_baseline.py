"""The Tables 4.1–4.4 runner: end to end (--quick), every row, files, and a measured bound."""

from __future__ import annotations

import contextlib
import csv
import io

import numpy as np
import pytest

from baselines.estimator_tables import (
    MEAS_ROW,
    SIGMA_METRICS,
    SIGMA_POINT,
    SIGMA_TABLE_FILTERS,
    TRUTH_ROW,
)
from baselines.estimators import FILTER_ROWS, NOISES, PROFILES, Recording, estimation_errors, main
from baselines.thesis import TABLES4
from formation_env.leader_state import THETA, V, X


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("estimators")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["--quick", "--no-progress", "--out", str(out)]) == 0
    with (out / "estimators.csv").open() as fh:
        rows = {(r["noise"], r["filter"], r["profile"]): r for r in csv.DictReader(fh)}
    with (out / "estimators_formation.csv").open() as fh:
        form = {(r["noise"], r["filter"], r["profile"]): r for r in csv.DictReader(fh)}
    return out, buf.getvalue(), rows, form


def test_quick_cli_writes_every_row_and_file(quick) -> None:
    out, printed, rows, form = quick
    for noise in NOISES:
        assert f"process noise `{noise}`" in printed
    for row in (*FILTER_ROWS, MEAS_ROW, TRUTH_ROW):
        assert f"| {row} |" in printed
    for f in ("ekf", "sppf"):  # the thesis's averages beside ours
        assert f"| {TABLES4['avg'][f][0]:.4g} |" in printed, f
    assert "elapsed" in printed and "load average" in printed
    for heading in ("#### Goal check", "#### Ranking"):
        assert printed.count(heading) == len(NOISES), heading
    sigma_heads = printed.count("#### Predicted σ vs RMS error")
    assert sigma_heads == len(NOISES) * len(SIGMA_TABLE_FILTERS)
    # judged at the tuned noise: its tables come first, the thesis's follow with the evidence
    assert printed.index("process noise `tuned` (judged") < printed.index("process noise `thesis`")
    assert printed.count("#### The thesis's `vc_wc` against the σ its noise allows") == 1
    assert "| vd_wd: IMM / best sigma-point |" in printed
    assert "| vd_wd: IMM / best thesis |" in printed
    assert printed.count("| **all cells** |") == len(NOISES)
    profiles = (*PROFILES, "avg")
    want = {(n, f, p) for n in NOISES for f in (*FILTER_ROWS, MEAS_ROW) for p in profiles}
    assert set(rows) == want
    assert set(form) == {
        (n, f, p) for n in NOISES for f in (*FILTER_ROWS, TRUTH_ROW) for p in profiles
    }
    for key, r in rows.items():
        assert np.isfinite(float(r["pos_mean"])) and np.isfinite(float(r["d_mean"]))
        if key[1] != MEAS_ROW:
            assert np.isfinite(float(r["v_mean"])) and float(r["us_per_filter_step"]) > 0
            assert 0.0 <= float(r["nees_in_mean"]) <= 1.0
            assert all(float(r[f"{k}_mean"]) > 0 for k, _ in SIGMA_METRICS)
    assert all(np.isfinite(float(r["e_d_mean"])) for r in form.values())
    md = (out / "estimators.md").read_text()
    assert md.count("| ekf |") == 2 * (len(PROFILES) + 1) + 2  # estimation sections + formation
    # every per-profile section shows the thesis's row of ekf, ukf, cdkf and sppf
    for p in PROFILES:
        section = md.split(f"#### profile {p}\n", 1)[1].split("####", 1)[0]
        for f in ("ekf", "ukf", "cdkf", "sppf"):
            row = next(r for r in section.splitlines() if r.startswith(f"| {f} |"))
            assert f"| {TABLES4[p][f][0]:.4g} |" in row, (p, f)
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == {f"fig4_{f}_{n}.png" for f in FILTER_ROWS for n in NOISES}
    assert all((out / p).stat().st_size > 10_000 for p in pngs)
    with (out / "estimators_raw.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == len(NOISES) * (len(FILTER_ROWS) + 1) * 5 * 5


def test_vc_wc_sigma_point_position_beats_raw_measurement(quick) -> None:
    # Measured (--quick, seed 0): raw measurement 0.23 m; thesis noise 0.053 m, tuned 0.071 m.
    _, _, rows, _ = quick
    for noise in NOISES:
        raw = float(rows[(noise, MEAS_ROW, "vc_wc")]["pos_mean"])
        assert 0.15 < raw < 0.30  # σ 0.1 m and 5° at 1–3 m, plus the own-pose noise
        for f in SIGMA_POINT:
            r = rows[(noise, f, "vc_wc")]
            assert float(r["pos_mean"]) < 0.4 * raw, (noise, f)
            assert float(r["d_mean"]) < 0.6 * float(rows[(noise, MEAS_ROW, "vc_wc")]["d_mean"])
        # the square-root forms are the full forms on the same data
        for sr, full in (("srukf", "ukf"), ("srcdkf", "cdkf")):
            a, b = (float(rows[(noise, k, "vc_wc")]["pos_mean"]) for k in (sr, full))
            assert a == pytest.approx(b, rel=1e-6)


def test_vc_wc_predicted_sigma_is_consistent(quick) -> None:
    # Measured (--quick, seed 0), ukf on vc_wc: pos RMS / σ = 0.91 (thesis noise), 0.96
    # (tuned); θ 0.79, 0.91. v and ω sit below their σ (the leader's v, ω are constant,
    # the filter's model lets them walk).
    _, _, rows, _ = quick
    for noise in NOISES:
        r = rows[(noise, "ukf", "vc_wc")]
        for sd, err in SIGMA_METRICS:
            ratio = float(r[f"{err}_mean"]) / float(r[f"{sd}_mean"])
            lo = 0.6 if err in ("pos", "theta") else 0.2
            assert lo < ratio < 1.3, (noise, err, ratio)


def test_estimation_errors_definition() -> None:
    T, W, N = 3, 1, 1
    leader = np.zeros((T, W, N, 5))
    leader[..., V], leader[..., X], leader[..., THETA] = 0.3, 2.0, 0.0  # follower at origin
    pose = np.zeros((T, W, N, 3))
    rec = Recording(
        time=np.arange(T) * 0.5,
        z=np.zeros((T, W, N, 3)),
        seen=np.ones((T, W, N), bool),
        pose_meas=pose,
        pose=pose,
        leader=leader,
        err=np.zeros((T, W, N, 3)),
    )
    assert all(np.allclose(e, 0.0) for e in estimation_errors(leader, rec).values())
    est = leader.copy()
    est[..., X] = 2.5  # 0.5 m farther along the line of sight: d only
    est[..., THETA] = np.pi - 0.1  # a large heading error, still inside (−π, π]
    e = estimation_errors(est, rec)
    assert np.allclose(e["d"], 0.5) and np.allclose(e["pos"], 0.5)
    assert np.allclose(e["theta"], np.pi - 0.1)
    # β = −θ + π + atan2(Δy, Δx): the θ error enters β with the opposite sign
    assert np.allclose(e["beta"], -(np.pi - 0.1))
    raw = estimation_errors(est, rec, has_velocity=False)
    assert np.isnan(raw["v"]).all() and np.isnan(raw["w"]).all()


def test_sensor_scale_ablation_shrinks_the_steady_error_and_is_validated() -> None:
    """With R fixed at the thesis's, a quieter simulated sensor gives smaller vc_wc errors."""
    from baselines.estimators import EstimationConfig, record, run_filter

    def theta_rms(scale: float) -> float:
        cfg = EstimationConfig(
            filters=("ukf",), profiles=("vc_wc",), noises=("thesis",), seeds=1,
            warmup_steps=40, steps=160, formation=False, sensor_scale=scale,
        )  # fmt: skip
        rec = record(cfg)
        run = run_filter("ukf", "thesis", rec, cfg)
        e = run.mean[..., 4] - rec.leader[..., 4]
        e = (e + np.pi) % (2 * np.pi) - np.pi
        return float(np.sqrt(np.mean(e[rec.time >= 0] ** 2)))

    assert theta_rms(0.25) < 0.5 * theta_rms(1.0)
    with pytest.raises(ValueError, match=r"EstimationConfig\.sensor_scale must be > 0"):
        EstimationConfig(sensor_scale=0.0)


def test_estimation_config_is_chapter_4s_and_is_validated() -> None:
    from baselines.estimators import EstimationConfig
    from baselines.experiment import ExperimentConfig

    cfg = EstimationConfig()
    assert isinstance(cfg, ExperimentConfig)
    assert (cfg.dt, cfg.motion_noise, cfg.sensor_noise, cfg.expert) == (0.5, False, True, "hybrid")
    assert cfg.profiles == PROFILES and cfg.filters == FILTER_ROWS and cfg.noises == NOISES
    assert cfg.filter_params("sppf", 3) == {"n_particles": 25, "rng": 3}
    assert cfg.filter_params("ukf", 3) == {}
    with pytest.raises(ValueError, match=r"EstimationConfig\.filters must be a non-empty subset"):
        EstimationConfig(filters=("kf",))
    with pytest.raises(ValueError, match=r"EstimationConfig\.noises must be a non-empty subset"):
        EstimationConfig(noises=())
    with pytest.raises(ValueError, match=r"EstimationConfig\.controllers must name one expert"):
        EstimationConfig(controllers=("hybrid", "lyapunov"))
    with pytest.raises(ValueError, match=r"EstimationConfig\.particles must be an int >= 2, got 1"):
        EstimationConfig(particles=1)
    with pytest.raises(ValueError, match=r"EstimationConfig\.profiles must be deterministic"):
        EstimationConfig(profiles=("random",))


def test_thesis_vc_wc_omega_and_theta_lie_below_the_sigma_its_noise_allows(quick) -> None:
    """The evidence printed beside the thesis-noise tables: our UKF is consistent on
    vc_wc at the thesis's noise, and the thesis's ω and θ there lie below its σ."""
    _, printed, rows, _ = quick
    r = rows[("thesis", "ukf", "vc_wc")]
    assert 0.83 < float(r["nees_mean"]) < 12.8
    section = printed.split("#### The thesis's `vc_wc` against the σ", 1)[1].split("###", 1)[0]
    for metric, j, key in (("ω [rad/s]", 1, "sd_w"), ("θ [rad]", 4, "sd_theta")):
        line = next(x for x in section.splitlines() if x.startswith(f"| {metric} |"))
        ratios = [float(c) for c in line.strip("|").split("|")[-3:]]
        assert all(x < 1.0 for x in ratios), (metric, ratios)
        assert TABLES4["vc_wc"]["ekf"][j] < float(r[f"{key}_mean"])


def test_imm_is_the_best_filter_at_the_tuned_noise(quick) -> None:
    """The IMM's quiet and turning modes: ω and the closed loop's e_d well below the
    single tuned model's (measured, --quick: ω 0.0106 vs 0.0206 rad/s, e_d 0.056 vs
    0.080 m), its NEES inside χ²₅'s interval."""
    _, _, rows, form = quick
    imm, ukf = rows[("tuned", "imm", "avg")], rows[("tuned", "ukf", "avg")]
    assert float(imm["w_mean"]) < 0.7 * float(ukf["w_mean"])
    assert 0.83 < float(imm["nees_mean"]) < 12.8
    e_imm, e_ukf = (float(form[("tuned", f, "avg")]["e_d_mean"]) for f in ("imm", "ukf"))
    assert e_imm < 0.8 * e_ukf
