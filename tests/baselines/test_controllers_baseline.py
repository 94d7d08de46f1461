"""The Table 3.2 runner: end to end, paired start poses, and closed-loop bounds (noise off)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from baselines.controllers import CONTROLLERS, OFFSET_ROW, main, run_experiment
from baselines.experiment import ExperimentConfig, run_controller
from baselines.thesis import TABLE3_2, TABLE3_2_PROFILES
from controllers import achievable_heading
from formation_env.config import FormationConfig


def test_quick_cli_runs_end_to_end(tmp_path, capsys) -> None:
    assert main(["--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    for row in (*CONTROLLERS, OFFSET_ROW):
        assert f"| {row} |" in printed
    assert "thesis e_d" in printed and "elapsed" in printed
    thesis = TABLE3_2["avg"]["controller 1"][0]
    assert f"| {thesis:.4f} |" in printed  # the thesis beside ours
    with (tmp_path / "table3_2.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    got = {(r["controller"], r["profile"]) for r in rows}
    want = {(c, p) for c in (*CONTROLLERS, OFFSET_ROW) for p in (*TABLE3_2_PROFILES, "avg")}
    assert got == want
    assert all(np.isfinite(float(r["e_d_mean"])) for r in rows)
    with (tmp_path / "table3_2_per_follower.csv").open() as fh:
        assert (
            len(list(csv.DictReader(fh))) == len(want) // 4 * 3 * 5
        )  # rows × profiles × followers
    md = (tmp_path / "table3_2.md").read_text()
    assert md.count("| static_fl @ offset |") == 4
    # the offset row sits beside the thesis's controller 3, as static_fl does
    avg = md.split("#### profile 1", 1)[0]
    c3 = f"| {TABLE3_2['avg']['controller 3'][0]:.4f} |"
    for row in ("static_fl", OFFSET_ROW):
        assert c3 in next(r for r in avg.splitlines() if r.startswith(f"| {row} |")), row
    assert "| – | – | – | – |" in next(r for r in avg.splitlines() if r.startswith("| hybrid |"))
    pngs = {p.name for p in tmp_path.glob("*.png")}
    assert {f"errors_{c}.png" for c in CONTROLLERS} <= pngs
    for prof in TABLE3_2_PROFILES:
        assert {f"velocities_{prof}.png", f"trajectories_{prof}.png"} <= pngs
    assert all((tmp_path / p).stat().st_size > 10_000 for p in pngs)


def test_noise_off_vc_wc_bounds() -> None:
    cfg = ExperimentConfig(
        controllers=("static_fl", "dynamic_fl", "hybrid", "blended_hybrid"),
        profiles=("vc_wc",),
        seeds=1,
        warmup_steps=300,
        steps=100,
        motion_noise=False,
        sensor_noise=False,
    )
    s = {row: by["avg"] for row, by in run_experiment(cfg, progress=False).summary.items()}
    for row in ("dynamic_fl", "hybrid", "blended_hybrid", OFFSET_ROW):
        assert s[row]["e_d"][0] < 2e-3, row  # [m]
        assert s[row]["e_beta"][0] < 0.2, row  # [deg]
        assert s[row]["e_p"][0] < 5e-3, row  # [m]
    # controller 3 converges its offset point; its origin sits o = 0.3 m behind, off the slot
    assert s["static_fl"]["e_p"][0] == pytest.approx(0.3, abs=0.01)
    assert s["static_fl"]["e_d"][0] > 0.1
    assert s["static_fl"]["e_beta"][0] > 5.0
    # a follower on its slot of a turning formation keeps the geometric heading offset
    slot = FormationConfig(formation="table3_1").slots
    geometric = np.degrees(np.mean(np.abs(achievable_heading(0.3, 0.05, slot))))
    assert s["blended_hybrid"]["e_theta"][0] == pytest.approx(geometric, abs=0.2)
    assert s["blended_hybrid"]["e_theta_ach"][0] < 0.2


def test_every_controller_starts_from_the_same_poses() -> None:
    cfg = ExperimentConfig(profiles=("vc_wc", "vd_wd"), seeds=2, warmup_steps=0, steps=3)
    runs = [run_controller(name, cfg) for name in ("lyapunov", "dynamic_fl")]
    np.testing.assert_array_equal(runs[0].pose[0], runs[1].pose[0])
    np.testing.assert_array_equal(runs[0].leader[0], runs[1].leader[0])
    assert not np.array_equal(runs[0].pose[0, 0], runs[0].pose[0, 1])  # seeds differ


def test_bad_arguments_are_refused(capsys) -> None:
    with pytest.raises(ValueError, match=r"ExperimentConfig.controllers must be"):
        ExperimentConfig(controllers=("pid",))
    with pytest.raises(ValueError, match=r"ExperimentConfig.profiles must be deterministic"):
        ExperimentConfig(profiles=("random",))
    with pytest.raises(ValueError, match=r"ExperimentConfig.seeds must be an int >= 1"):
        ExperimentConfig(seeds=0)
    with pytest.raises(SystemExit) as exc:
        main(["--controllers", "pid"])
    assert exc.value.code == 2
    assert "controllers must be" in capsys.readouterr().err


def test_noise_text_names_a_mixed_setting() -> None:
    from baselines.controllers import noise_text

    assert noise_text(ExperimentConfig()) == "on"
    assert noise_text(ExperimentConfig(motion_noise=False, sensor_noise=False)) == "off"
    assert noise_text(ExperimentConfig(sensor_noise=False)) == "motion on, sensor off"


def test_compare_takes_the_table3_2_options(capsys) -> None:
    from baselines import compare

    with pytest.raises(SystemExit) as exc:
        compare.main(["--model", "missing.zip", "--noise-off", "--controllers", "lyapunov"])
    assert exc.value.code == 2
    assert "--model missing.zip does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare.main(["--help"])
    text = capsys.readouterr().out
    for flag in ("--noise-off", "--controllers", "--model", "--no-gif", "--quick"):
        assert flag in text, flag
