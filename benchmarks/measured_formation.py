"""Formation keeping on the measured leader: each expert fed by each filter.

The followers see their leader only through the sensor (``leader_info="measured"``);
an :class:`estimators.VectorLeaderStateEstimator` (tuned noise) adds the
``leader_estimate`` the expert reads. Prints, per expert and filter, the RMS of e_d
[m] per profile and their mean (follower mean, then seed mean), and the filter's ω RMS
[rad/s]; first, per expert, the same e_d with the leader state communicated (row
``truth``, no filter), the reference the filters are judged against. Two settings:

* ``table3_2``: Table 3.2's (:class:`baselines.experiment.ExperimentConfig` defaults:
  dt = 0.1 s, ``vc_wc``, ``vc_wd``, ``vd_wd``, 3 seeds, wheel slip and sensor noise on);
* ``tables4``: Tables 4.1–4.4's (:class:`baselines.estimators.EstimationConfig`
  defaults: dt = 0.5 s, five profiles, 5 seeds, no wheel slip), where
  ``python -m baselines.estimators`` runs the hybrid only.

Run: ``python benchmarks/measured_formation.py --setting table3_2 --filters imm ukf
--experts hybrid dynamic_fl``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from baselines.estimators import EstimationConfig
from baselines.experiment import ExperimentConfig, make_policy_env, rms, rollout
from controllers import EXPERTS, expert_policy
from estimators import FILTERS
from formation_env.leader_state import OMEGA

SETTINGS = ("table3_2", "tables4")


def config(setting: str, seeds: int | None) -> ExperimentConfig:
    """The experiment of ``setting`` (seeds overridden when given)."""
    cfg: ExperimentConfig = EstimationConfig() if setting == "tables4" else ExperimentConfig()
    return cfg if seeds is None else replace(cfg, seeds=seeds)


def measured_run(
    cfg: ExperimentConfig, filt: str | None, expert: str
) -> tuple[np.ndarray, float | None]:
    """(e_d RMS per profile (P,), ω RMS of the filter) of ``expert`` fed by ``filt``.

    ``filt=None``: the leader communicated, no filter (ω RMS None).
    """
    info_kind = "communicated" if filt is None else "measured"
    env = make_policy_env(cfg, filt, leader_info=info_kind)
    fol = np.array([i for i, a in enumerate(env.agents) if a.startswith("follower_")])

    def take(obs: np.ndarray, info: dict) -> dict:
        rec = {"err": info["formation_error"][:, fol]}
        if filt is not None:
            rec["est"] = info["estimator"]["error"][:, fol, OMEGA]
        return rec

    rec = rollout(env, expert_policy(expert, env), cfg, take)
    e_d = cfg.per_world(rms(cfg.profile_phase(rec["err"][..., 0]))).mean(axis=(1, 2))
    if filt is None:
        return e_d, None
    return e_d, float(cfg.per_world(rms(cfg.profile_phase(rec["est"]))).mean())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--setting",
        choices=SETTINGS,
        default="tables4",
        help="table3_2: dt 0.1 s, 3 profiles, 3 seeds, wheel slip; tables4: dt 0.5 s, "
        "5 profiles, 5 seeds, no slip (default: tables4)",
    )
    p.add_argument(
        "--filters",
        nargs="+",
        default=["imm", "ukf"],
        choices=FILTERS,
        metavar="NAME",
        help=f"filters feeding the experts, of {', '.join(FILTERS)} (default: imm ukf)",
    )
    p.add_argument(
        "--experts",
        nargs="+",
        default=["hybrid", "blended_hybrid", "dynamic_fl"],
        choices=sorted(EXPERTS),
        metavar="NAME",
        help=f"experts, of {', '.join(sorted(EXPERTS))} "
        "(default: hybrid blended_hybrid dynamic_fl)",
    )
    p.add_argument(
        "--seeds", type=int, default=None, help="seeds per profile (default: the setting's)"
    )
    args = p.parse_args()
    cfg = config(args.setting, args.seeds)
    print(f"{args.setting}: profiles {', '.join(cfg.profiles)}, {cfg.seeds} seeds, dt {cfg.dt} s")
    for expert in args.experts:
        for filt in (None, *args.filters):
            t0 = time.perf_counter()
            e_d, e_w = measured_run(cfg, filt, expert)
            per = " ".join(f"{x:.4f}" for x in e_d)
            w = "-" if e_w is None else f"{e_w:.4f}"
            print(
                f"{filt or 'truth':6s} {expert:16s} e_d [{per}] mean {e_d.mean():.4f} m | "
                f"ω RMS {w:6s} rad/s | {time.perf_counter() - t0:.0f} s",
                flush=True,
            )


if __name__ == "__main__":
    main()
