"""The DES shield around a learned policy: the shipped PPO follower, trained in the open
world, driven through the office with and without the shield; and the team reference
the shield hands any policy in place of its nominal slot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.navigation.follower import ShieldedPolicy, des_expert
from formation_env.tasks import get_task
from formation_env.vector import FormationVectorEnv

SHIPPED = Path(__file__).resolve().parents[3] / "examples" / "models" / "ppo_follower.zip"
B = 6


def _office_run(shield: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """Follower collisions per world until its episode ends, goals reached, overrides."""
    pytest.importorskip("stable_baselines3")
    from formation_env.integrations.sb3 import SB3Policy

    env = FormationVectorEnv(
        B,
        scenario="office",
        leader="des",
        formation="wedge",
        n_followers=4,
        leader_info="communicated",
        max_cycles=600,
    )
    obs, _ = env.reset(seed=0)
    ppo = SB3Policy.load(SHIPPED, env)
    policy = ShieldedPolicy(ppo, des_expert(env), enabled=shield)
    live = np.ones(B, bool)
    hits = np.zeros(B, np.int64)
    reached = np.zeros(B, bool)
    for _ in range(600):  # bounded by max_cycles
        obs, _, _, truncated, infos = env.step(policy.act_batch(obs))
        hits[live] = infos["robot_collisions"][live, 1:].sum(-1)  # before an auto-reset
        reached |= live & infos["goal_reached"]  # the leader arrived
        live &= ~(infos["goal_reached"] | truncated[:, 0])
        if not live.any():
            break
    return hits, reached, policy.overrides


def test_shield_keeps_an_open_world_policy_off_the_office_furniture(one_torch_thread):
    bare, _, none = _office_run(shield=False)
    shielded, _, overrides = _office_run(shield=True)
    assert none == 0 and overrides > 0
    assert np.all(bare > 0)  # the learned follower alone hits the office, every world
    assert shielded.sum() * 10 <= bare.sum()
    assert (shielded == 0).sum() >= B - 1
    # (the DES leader paces itself by its team's lag: within 60 s it need not arrive)


class DriveToSlot:
    """A scripted stand-in for a learned follower: it drives at the slot point of its
    observation (``slot_ego``, in its own frame), turning toward it first. It knows
    nothing of walls, team mates or the team layer."""

    def __init__(self, env: FormationVectorEnv) -> None:
        self.ego = env.obs_layout["slot_ego"]
        robot = env.config.robot
        self.v_max, self.w_max = robot.v_max, robot.w_max

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        ego = np.asarray(obs, float)[..., self.ego]
        dist, bearing = np.hypot(ego[..., 0], ego[..., 1]), np.arctan2(ego[..., 1], ego[..., 0])
        v = np.where(dist > 0.05, np.minimum(0.8 * dist, self.v_max), 0.0)
        v *= np.maximum(np.cos(bearing), 0.0) ** 2
        w = np.clip(1.5 * bearing, -self.w_max, self.w_max) * (dist > 0.05)
        return np.stack([v / self.v_max, w / self.w_max], -1)


def _navigate(team_reference: bool, seed: int, steps: int) -> tuple[bool, int, float]:
    """``DriveToSlot`` behind the shield on one ``navigate`` episode: (team arrived,
    contact onsets, the largest gap between the slot rows it saw and the expert's
    reference, over the steps with a reference sent)."""
    task = get_task("navigate")
    env = FormationVectorEnv(1, **{**task.env_config(), "max_cycles": steps})
    obs, _ = env.reset(seed=seed)
    expert, policy = des_expert(env), DriveToSlot(env)
    seen: list[np.ndarray] = []

    def watched(rows: np.ndarray) -> np.ndarray:
        seen.append(rows)
        return policy(rows)

    shield = ShieldedPolicy(watched, expert, team_reference=team_reference)
    slot, gap = env.obs_layout["slot"], 0.0
    for _ in range(steps):  # bounded: the episode ends at team arrival or truncation
        given = obs.copy()
        act = shield.act_batch(obs)
        assert np.array_equal(obs, given)  # the shield does not write into the env's rows
        if expert.channel.sent[0]:
            gap = max(
                gap, float(np.abs(seen[-1][0, expert.rows][:, slot] - expert.reference[0]).max())
            )
        obs, _, terminated, truncated, infos = env.step(act)
        if terminated[0].any() or truncated[0].any():
            break
    return bool(infos["team_arrived"][0]), int(infos["robot_collisions"][0].sum()), gap


def test_a_slot_tracker_behind_the_shield_follows_the_team_reference_to_arrival():
    """A policy that only drives at its observed slot reaches team arrival in the office
    behind the shield when it sees the team's reference (within 90 s, no contact); fed
    the nominal slot (the thesis's shield), it chases slots through walls and does not."""
    arrived, contacts, gap = _navigate(True, seed=1_000_000, steps=900)
    assert arrived and contacts == 0
    assert gap < 1e-5  # float32 rows: the reference itself
    nominal, _, gap = _navigate(False, seed=1_000_000, steps=900)
    assert not nominal
    assert gap > 0.5  # the nominal slot is not the team's reference


def test_the_policy_sees_the_reference_point_in_its_own_frame_and_the_expert_acts_as_alone():
    """``slot_ego`` of the rows the policy sees is the expert's reference point relative
    to the follower's measured pose; the expert behind the shield keeps the state of the
    same expert run alone (it acts on the rows as given)."""
    env = FormationVectorEnv(2, **get_task("navigate").env_config())
    obs, _ = env.reset(seed=1_000_000)
    alone, behind = des_expert(env), des_expert(env)
    seen: list[np.ndarray] = []

    def idle(rows: np.ndarray) -> np.ndarray:
        seen.append(rows)
        return np.zeros((*rows.shape[:2], 2))

    shield = ShieldedPolicy(idle, behind)
    L = env.obs_layout
    for _ in range(150):
        act = alone.act_batch(obs)
        shield.act_batch(obs)
        for name in ("target", "target_vel", "reference", "xi"):
            np.testing.assert_array_equal(getattr(behind, name), getattr(alone, name))
        np.testing.assert_array_equal(behind.des.state, alone.des.state)
        view = seen[-1][:, behind.rows].astype(float)
        own, ego = view[..., L["pose"]], view[..., L["slot_ego"]]
        c, s = np.cos(own[..., 2]), np.sin(own[..., 2])
        point = own[..., :2] + np.stack(
            [c * ego[..., 0] - s * ego[..., 1], s * ego[..., 0] + c * ego[..., 1]], -1
        )
        np.testing.assert_allclose(point, behind.target, atol=1e-4)
        obs, *_ = env.step(act)
    assert behind.channel is not None and behind.channel.sent.all()


def _longest_hold(take_over_held: bool, steps: int) -> tuple[int, int]:
    """A policy that drives straight ahead at full speed behind the shield in the office:
    (the longest run of steps its own command drove and the governor held it to a
    crawl, the follower-steps the expert drove)."""
    env = FormationVectorEnv(1, **{**get_task("navigate").env_config(), "max_cycles": steps})
    obs, _ = env.reset(seed=1_000_000)
    expert = des_expert(env)
    ahead = lambda rows: np.tile([1.0, 0.0], (*rows.shape[:2], 1))  # noqa: E731
    shield = ShieldedPolicy(ahead, expert, take_over_held=take_over_held)
    crawl = 0.1 / env.config.robot.v_max  # 0.1 m/s as an action
    run, longest, driven = np.zeros(expert.N, np.int64), 0, 0
    for _ in range(steps):  # bounded by max_cycles
        act = shield.act_batch(obs)
        held = ~shield.replaced[0] & (np.abs(act[0, expert.rows, 0]) < crawl)
        run = np.where(held, run + 1, 0)
        longest, driven = max(longest, int(run.max())), driven + int(shield.replaced.sum())
        obs, _, terminated, truncated, _ = env.step(act)
        if terminated[0].any() or truncated[0].any():
            break
    return longest, driven


def test_the_expert_takes_over_a_policy_the_governor_holds_against_a_wall():
    """Driving blindly ahead, a follower soon meets an office wall. The governor stops
    it there; the expert takes over once that has lasted ``block_after`` (0.3 s, three
    steps), so the policy is never left held for long. Without the take-over, the policy
    presses against the wall for most of the run."""
    longest, driven = _longest_hold(True, 300)
    assert longest <= 4 and driven > 0
    held_on, _ = _longest_hold(False, 300)
    assert held_on > 100
