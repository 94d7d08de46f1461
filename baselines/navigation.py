"""Chapter 5 runner: does the formation arrive, together, without touching anything?

Per map and formation, ``--seeds`` worlds run in one batched simulator (world b has
seed ``--base-seed`` + b) with the scripted ``des`` leader and the followers'
``expert_policy("des", env)``, in the env's own episode semantics (v1): a world's
episode ends at *team arrival* (the leader within ``goal_radius`` of the goal, every
follower within 0.75 m of its feasible slot and seeing its leader) or at
``--max-seconds``. After a team arrival the world steps on for a *settle* of
``--settle-seconds`` (60 s; ``terminate_on_arrival=False``) in which only contacts,
rooms and the end state are measured.

Metrics (pure functions of the recorded traces below; "episode" = steps 1 … arrival
or the time limit, "window" = the episode plus its settle, "end" = the window's last
step):

- team arrivals (seeds), leader arrivals (the leader alone reached the goal), time to
  team arrival;
- each follower's distance from its feasible slot at the end;
- share of all episode steps within 0.3 / 0.5 / 1.0 m of the feasible slot;
- door lag: ``|p_f − p_l| − d^d`` over the episode steps in which the leader is within
  1 m of a door segment of the map (mean and max);
- wrong-room followers: the body entered a room (wholly inside its rectangle) the
  leader's centre never entered during the window, or the follower ends in another
  room than the leader; stuck followers: in some 30 s of the episode the follower
  moved less than 1 m while the leader moved more than 1 m (net displacement);
- contact onsets of every robot (leader included), in the episode and in the settle;
- median |e_d| of the followers in the obstacle and wall states with formation (O2F2,
  O3F2); followers ending in O1F1;
- follower DES transitions per minute, and visits shorter than 0.5 s (between two
  transitions) per minute, over the episode;
- corridor, ``column``: the lag of each queue position, mean over the episode of
  (distance behind the leader along the corridor's axis − d^d).

Writes ``navigation.csv`` (one row per map, formation, form, seed and follower),
``navigation.md`` (a table per map with the targets beside the measured values,
marked met / not met) and per map the figures ``nav_<map>_paths.png`` (paths, end
positions and feasible goal slots, Fig. 5.9), ``nav_<map>_errors.png`` (slot error
traces, Fig. 5.11), ``nav_<map>_des.png`` (DES states, Fig. 5.12) and ``nav_<map>.gif``
(world 0 of the first formation).

The navigation policy is reached through :func:`make_policy` and
:func:`des_state_codes` only; everything else reads the simulator.

Run ``python -m baselines.navigation`` (``--quick``: 3 seeds, one formation per map).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import report
from formation_env.geometry import segment_distance

__all__ = [
    "FORMATIONS",
    "Trace",
    "column_lag",
    "contacts",
    "des_rates",
    "des_state_codes",
    "door_lag",
    "first_arrival",
    "first_world",
    "main",
    "make_policy",
    "median_abs_in_states",
    "room_index",
    "run",
    "slot_shares",
    "stuck_followers",
    "summarize",
    "windows",
    "wrong_room",
]

#: Formations run on each map by default (``None``: the map's default formation).
FORMATIONS: dict[str, tuple[str | None, ...]] = {
    "office": ("line", "wedge", "diamond", "triangle"),
    "corridor": ("line", "column", "wedge", "diamond", "triangle"),
    "obstacles": (None,),
}
#: Thresholds of the slot-share metric [m].
SHARES = (0.3, 0.5, 1.0)
#: The leader "passes a door" within this distance of a door segment [m].
DOOR_ZONE = 1.0
#: Stuck: less than STUCK_MOVE [m] in STUCK_SECONDS while the leader moved more.
STUCK_SECONDS, STUCK_MOVE = 30.0, 1.0
#: Visits of a DES state shorter than this count as chattering [s].
SHORT_VISIT = 0.5
#: Follower states with formation and an obstacle or a wall (Sec. 5.4.2).
AVOID_STATES = ("O2F2", "O3F2")
#: The follower state "leader lost, stationary".
LOST_STATE = "O1F1"
#: Arrival deadline of the office targets [s].
OFFICE_DEADLINE = 120.0


# ---------------------------------------------------------------------- policy adapter
def make_policy(env: Any, form: str) -> Any:
    """The followers' navigation policy for ``env`` (``act_batch(obs (B, A, D))``)."""
    from controllers import expert_policy

    return expert_policy("des", env, form=form)


def des_state_codes(
    env: Any, policy: Any
) -> tuple[NDArray[np.int64], NDArray[np.int64], tuple[str, ...], tuple[str, ...]]:
    """DES states of the leader and the followers now, as integer codes.

    The only function that reads the navigation policy's internals.

    Returns:
        ``(leader (B,), followers (B, N), leader_names, follower_names)``: code k
        stands for ``names[k]``.
    """
    leader = env.scripted_leader
    lnames, fnames = tuple(leader.des.states), tuple(policy.des.states)
    return leader.des.state.copy(), policy.des.state.copy(), lnames, fnames


# ---------------------------------------------------------------------- traces
@dataclass(frozen=True)
class Trace:
    """One batched run: index 0 of the time axis is the reset state.

    Attributes:
        pose: Robot poses, shape (T, B, R, 3) [m, m, rad] (robot 0 the leader).
        slot_xy: Feasible slots, shape (T, B, N, 2) [m].
        slot_found: False where no feasible slot was found, shape (T, B, N).
        slot_error: Follower distance from its feasible slot, shape (T, B, N) [m].
        e_d: ``d^d − d``, shape (T, B, N) [m].
        collisions: Cumulative contact onsets per robot, shape (T, B, R).
        goal_reached: The leader at the goal, shape (T, B).
        team_arrived: Team arrival, shape (T, B).
        leader_state: Leader DES codes, shape (T, B).
        follower_state: Follower DES codes, shape (T, B, N).
        leader_names: Names of the leader codes.
        follower_names: Names of the follower codes.
        circles: Obstacles of each world, shape (B, K, 3) [m].
        slots: Desired ``(d^d, β^d, θ^d)``, shape (N, 3).
        dt: Control period [s].
        t_max: Arrival deadline [steps].
        settle: Settle after an arrival [steps].
    """

    pose: NDArray
    slot_xy: NDArray
    slot_found: NDArray
    slot_error: NDArray
    e_d: NDArray
    collisions: NDArray
    goal_reached: NDArray
    team_arrived: NDArray
    leader_state: NDArray
    follower_state: NDArray
    leader_names: tuple[str, ...]
    follower_names: tuple[str, ...]
    circles: NDArray
    slots: NDArray
    dt: float
    t_max: int
    settle: int


def first_world(trace: Trace) -> Trace:
    """The trace of world 0 alone (B = 1), for the figures."""
    one = {
        f.name: getattr(trace, f.name)[:, :1]
        for f in dataclasses.fields(Trace)
        if isinstance(getattr(trace, f.name), np.ndarray) and f.name not in ("circles", "slots")
    }
    return dataclasses.replace(trace, circles=trace.circles[:1], **one)


# ---------------------------------------------------------------------- metrics
def first_arrival(flags: NDArray, limit: int) -> NDArray[np.int64]:
    """First step in 1 … ``limit`` at which ``flags`` (T, B) holds, else −1; shape (B,)."""
    f = np.asarray(flags, dtype=bool).copy()
    f[0] = False
    f[limit + 1 :] = False
    return np.where(f.any(0), f.argmax(0), -1)


def windows(
    team_arrived: NDArray, t_max: int, settle: int
) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int64]]:
    """Episode and settle windows of each world.

    Args:
        team_arrived: Shape (T, B).
        t_max: Arrival deadline [steps].
        settle: Steps stepped on after an arrival.

    Returns:
        ``(arrival (B,), episode (T, B), window (T, B), end (B,))``: the arrival step
        (−1: none), steps 1 … arrival (or t_max), those plus the settle (and step 0),
        and the window's last step (capped at T − 1).
    """
    T = len(team_arrived)
    arrival = first_arrival(team_arrived, t_max)
    stop = np.where(arrival >= 0, arrival, min(t_max, T - 1))
    end = np.minimum(np.where(arrival >= 0, arrival + settle, stop), T - 1)
    t = np.arange(T)[:, None]
    return arrival, (t >= 1) & (t <= stop), t <= end, end


def at(x: NDArray, step: NDArray) -> NDArray:
    """``x[step[b], b]`` for every world: x shape (T, B, ...), step shape (B,)."""
    return x[step, np.arange(x.shape[1])]


def slot_shares(
    slot_error: NDArray, episode: NDArray, thresholds: Sequence[float] = SHARES
) -> NDArray:
    """Share of episode steps each follower spends within each threshold of its slot.

    Args:
        slot_error: Shape (T, B, N) [m].
        episode: Shape (T, B).
        thresholds: [m], shape (K,).

    Returns:
        Shares in [0, 1], shape (B, N, K).
    """
    within = slot_error[..., None] < np.asarray(thresholds)
    counted = (within & episode[:, :, None, None]).sum(0)
    return counted / np.maximum(episode.sum(0), 1)[:, None, None]


def door_lag(
    pose: NDArray, doors: NDArray, d_nominal: NDArray, episode: NDArray, zone: float = DOOR_ZONE
) -> tuple[NDArray, NDArray]:
    """``|p_f − p_l| − d^d`` of each follower, and where the leader passes a door.

    Args:
        pose: Shape (T, B, R, 3).
        doors: Door segments, shape (D, 4) [m].
        d_nominal: d^d of each follower, shape (N,) [m].
        episode: Shape (T, B).
        zone: The leader passes a door within this of its segment [m].

    Returns:
        ``(lag (T, B, N) [m], passing (T, B))``: passing is False everywhere without doors.
    """
    lead = pose[:, :, 0, :2]
    lag = np.linalg.norm(pose[:, :, 1:, :2] - lead[:, :, None], axis=-1) - d_nominal
    if len(doors) == 0:
        return lag, np.zeros(episode.shape, dtype=bool)
    passing = segment_distance(lead, doors).min(-1) < zone
    return lag, passing & episode


def room_index(xy: NDArray, rooms: NDArray, inset: float = 0.0) -> NDArray[np.int64]:
    """Index of the first room whose rectangle, shrunk by ``inset``, holds each point.

    Args:
        xy: Points, shape (..., 2) [m].
        rooms: Rectangles ``[xmin, xmax, ymin, ymax]``, shape (M, 4) [m].
        inset: Margin inside the walls [m] (the robot radius: the body wholly inside).

    Returns:
        Room indices, −1 where no room holds the point, shape (...).
    """
    x, y = xy[..., 0, None], xy[..., 1, None]
    r = np.asarray(rooms, dtype=float).reshape(-1, 4)
    inside = (
        (x >= r[:, 0] + inset)
        & (x <= r[:, 1] - inset)
        & (y >= r[:, 2] + inset)
        & (y <= r[:, 3] - inset)
    )
    return np.where(inside.any(-1), inside.argmax(-1), -1)


def wrong_room(
    pose: NDArray, rooms: NDArray, window: NDArray, end: NDArray, radius: float
) -> NDArray[np.bool_]:
    """Followers that entered a room the leader never entered, or end in another room.

    A follower *enters* a room when its body (centre ``radius`` inside the walls) is in
    it; the leader when its centre is. Both over the window.

    Args:
        pose: Shape (T, B, R, 3).
        rooms: Shape (M, 4); no rooms: nobody is ever in a wrong room.
        window: Shape (T, B).
        end: Last step of each window, shape (B,).
        radius: Robot radius [m].

    Returns:
        Shape (B, N).
    """
    B, R = pose.shape[1:3]
    M = len(rooms)
    if M == 0:
        return np.zeros((B, R - 1), dtype=bool)
    m = np.arange(M)
    body = room_index(pose[:, :, 1:, :2], rooms, radius)[..., None] == m  # (T, B, N, M)
    centre = room_index(pose[:, :, 0, :2], rooms)[..., None] == m  # (T, B, M)
    fol = (body & window[:, :, None, None]).any(0)
    lead = (centre & window[:, :, None]).any(0)
    visited = (fol & ~lead[:, None]).any(-1)
    last = room_index(at(pose, end)[..., :2], rooms)  # (B, R)
    return visited | (last[:, 1:] != last[:, :1])


def stuck_followers(
    pose: NDArray,
    episode: NDArray,
    steps: int,
    follower_move: float = STUCK_MOVE,
    leader_move: float = STUCK_MOVE,
) -> NDArray[np.bool_]:
    """Followers that in some ``steps`` of the episode moved < ``follower_move`` while
    the leader moved > ``leader_move`` (net displacements over the same span).

    Args:
        pose: Shape (T, B, R, 3).
        episode: Shape (T, B); spans may start at step 0 (the reset state).
        steps: Span length [steps].

    Returns:
        Shape (B, N).
    """
    T, B, R = pose.shape[:3]
    if T <= steps:
        return np.zeros((B, R - 1), dtype=bool)
    span = episode.copy()
    span[0] = True
    p = pose[..., :2]
    moved = np.linalg.norm(p[steps:] - p[:-steps], axis=-1)  # (T - steps, B, R)
    valid = span[steps:] & span[:-steps]
    hit = (moved[..., 1:] < follower_move) & (moved[..., :1] > leader_move) & valid[..., None]
    return hit.any(0)


def contacts(collisions: NDArray, stop: NDArray, end: NDArray) -> tuple[NDArray, NDArray]:
    """Contact onsets of every robot in the episode and in the settle.

    Args:
        collisions: Cumulative counts, shape (T, B, R), zero at step 0.
        stop: Last episode step, shape (B,).
        end: Last window step, shape (B,).

    Returns:
        ``(episode (B, R), settle (B, R))``.
    """
    ep = at(collisions, stop)
    return ep, at(collisions, end) - ep


def median_abs_in_states(
    e_d: NDArray, codes: NDArray, states: Sequence[int], episode: NDArray
) -> float | None:
    """Median |e_d| over the episode steps of followers in ``states``; None if none.

    Args:
        e_d: Shape (T, B, N) [m].
        codes: Follower DES codes, shape (T, B, N).
        states: Codes counted.
        episode: Shape (T, B).
    """
    sel = np.isin(codes, states) & episode[..., None]
    return float(np.median(np.abs(e_d[sel]))) if sel.any() else None


def des_rates(
    codes: NDArray, episode: NDArray, dt: float, short: float = SHORT_VISIT
) -> tuple[NDArray, NDArray]:
    """DES transitions and short visits per minute of each follower over the episode.

    A transition is a change of code between consecutive steps; a *short visit* is
    one that began and ended with a transition less than ``short`` apart (the visit
    from the reset state is not counted).

    Args:
        codes: Shape (T, B, N).
        episode: Shape (T, B).
        dt: Control period [s].
        short: [s].

    Returns:
        ``(transitions (B, N), short_visits (B, N))`` per minute.
    """
    change = np.zeros(codes.shape, dtype=bool)
    change[1:] = codes[1:] != codes[:-1]
    change &= episode[..., None]
    t = np.broadcast_to(np.arange(len(codes))[:, None, None], codes.shape)
    last = np.maximum.accumulate(np.where(change, t, -1), axis=0)
    before = np.concatenate([np.full((1, *codes.shape[1:]), -1), last[:-1]])
    brief = change & (before >= 0) & ((t - before) * dt < short - 1e-9)
    minutes = np.maximum(episode.sum(0), 1)[:, None] * dt / 60.0
    return change.sum(0) / minutes, brief.sum(0) / minutes


def column_lag(pose: NDArray, axis: NDArray, d_nominal: NDArray, episode: NDArray) -> NDArray:
    """Mean over the episode of (distance behind the leader along ``axis`` − d^d).

    Args:
        pose: Shape (T, B, R, 3).
        axis: Corridor centre line ``[x1, y1, x2, y2]`` in the driving direction.
        d_nominal: Shape (N,) [m].
        episode: Shape (T, B).

    Returns:
        Shape (B, N) [m].
    """
    u = (axis[2:] - axis[:2]) / np.linalg.norm(axis[2:] - axis[:2])
    behind = (pose[:, :, :1, :2] - pose[:, :, 1:, :2]) @ u - d_nominal  # (T, B, N)
    return (behind * episode[..., None]).sum(0) / np.maximum(episode.sum(0), 1)[:, None]


# ---------------------------------------------------------------------- one run
def run(
    scenario: str,
    formation: str | None,
    *,
    seeds: int,
    base_seed: int = 0,
    n_followers: int | None = None,
    form: str = "static",
    leader_info: str = "measured",
    max_seconds: float | None = None,
    settle_seconds: float = 60.0,
    progress: Any = None,
    gif_every: int = 0,
) -> tuple[Trace, Any, list[NDArray]]:
    """Record one map and formation over ``seeds`` worlds.

    Returns:
        ``(trace, world map, frames)``: frames of world 0 every ``gif_every`` steps
        (none when 0).
    """
    from formation_env.config import FormationConfig
    from formation_env.vector import FormationVectorEnv

    cfg: dict[str, Any] = {
        "scenario": scenario,
        "formation": formation,
        "n_followers": n_followers,
        "leader": "des",
        "leader_info": leader_info,
        "terminate_on_arrival": False,
    }
    probe = FormationConfig(**cfg)
    dt = probe.dt
    t_max = round((probe.episode_cycles * dt if max_seconds is None else max_seconds) / dt)
    settle = round(settle_seconds / dt)
    cfg["max_cycles"] = t_max + settle + 1
    env = FormationVectorEnv(seeds, render_mode="rgb_array" if gif_every else None, **cfg)
    sim = env.sim
    obs, _ = env.reset(seed=base_seed)
    policy = make_policy(env, form)
    rec: dict[str, list[NDArray]] = {}
    frames: list[NDArray] = []
    names: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())

    def record() -> None:
        nonlocal names
        lead, fol, lnames, fnames = des_state_codes(env, policy)
        names = (lnames, fnames)
        now = {
            "pose": sim.pose,
            "slot_xy": sim.slot_xy,
            "slot_found": sim.slot_found,
            "slot_error": sim.slot_error,
            "e_d": sim.err[..., 0],
            "collisions": sim.collisions,
            "goal_reached": sim.goal_reached,
            "team_arrived": sim.team_arrived,
            "leader_state": lead,
            "follower_state": fol,
        }
        for key, value in now.items():  # ten arrays over (B, ...) per step
            rec.setdefault(key, []).append(np.array(value, copy=True))

    def snap() -> None:
        frame = env.render(0)
        assert frame is not None  # render_mode="rgb_array" whenever gif_every > 0
        frames.append(frame)

    record()
    if gif_every:
        snap()
    arrival = np.full(seeds, -1)
    total = t_max + settle
    for k in range(1, total + 1):  # bounded by the deadline plus the settle
        obs = sim.step(policy.act_batch(obs)).obs
        record()
        if gif_every and k % gif_every == 0:
            snap()
        new = (arrival < 0) & sim.team_arrived & (k <= t_max)
        arrival[new] = k
        if progress is not None:
            progress.update(1)
        need = np.where(arrival >= 0, arrival + settle, t_max).max()
        if k >= need:
            if progress is not None:
                progress.update(total - k)
            break
    env.close()
    trace = Trace(
        **{k: np.stack(v) for k, v in rec.items()},
        leader_names=names[0],
        follower_names=names[1],
        circles=sim.circles.copy(),
        slots=sim.slots.copy(),
        dt=dt,
        t_max=t_max,
        settle=settle,
    )
    return trace, sim.world, frames


# ---------------------------------------------------------------------- summary
def summarize(
    trace: Trace, world: Any, radius: float, column: bool = False
) -> tuple[dict[str, Any], list[dict]]:
    """Metrics of one run: a summary and one row per seed and follower.

    Args:
        trace: The run.
        world: Its map (doors, rooms, axis).
        radius: Robot radius [m].
        column: The formation is a column: report the lag per queue position along
            the map's axis.
    """
    dt = trace.dt
    arrival, episode, window, end = windows(trace.team_arrived, trace.t_max, trace.settle)
    stop = np.where(arrival >= 0, arrival, np.minimum(trace.t_max, len(episode) - 1))
    d_nom = trace.slots[:, 0]
    B, N = trace.slot_error.shape[1:]
    shares = slot_shares(trace.slot_error, episode)
    lag, passing = door_lag(trace.pose, world.doors, d_nom, episode)
    lag_mask = passing[..., None] & np.ones(N, bool)
    rooms = np.array(list(world.rooms.values()), dtype=float).reshape(-1, 4)
    wrong = wrong_room(trace.pose, rooms, window, end, radius)
    stuck = stuck_followers(trace.pose, episode, round(STUCK_SECONDS / dt))
    c_ep, c_settle = contacts(trace.collisions, stop, end)
    fnames = trace.follower_names
    avoid = [fnames.index(s) for s in AVOID_STATES]
    med = median_abs_in_states(trace.e_d, trace.follower_state, avoid, episode)
    lost = at(trace.follower_state, end) == fnames.index(LOST_STATE)
    trans, brief = des_rates(trace.follower_state, episode, dt)
    end_err = at(trace.slot_error, end)
    leader_arrived = np.any(trace.goal_reached & episode, axis=0)
    arrived = arrival >= 0
    has_axis = column and world.axis is not None
    col = column_lag(trace.pose, world.axis, d_nom, episode) if has_axis else None
    queue = np.argsort(d_nom, kind="stable")
    infeasible = float((~trace.slot_found & episode[..., None]).sum() / max(episode.sum() * N, 1))
    summary: dict[str, Any] = {
        "seeds": B,
        "followers": N,
        "team_arrivals": int(arrived.sum()),
        "team_arrivals_deadline": int((arrived & (arrival * dt <= OFFICE_DEADLINE)).sum()),
        "leader_arrivals": int(leader_arrived.sum()),
        "arrival_time": (arrival[arrived] * dt) if arrived.any() else None,
        "end_slot_error": end_err.mean(0),
        "shares": shares.mean((0, 1)),
        "door_lag_mean": float(lag[lag_mask].mean()) if lag_mask.any() else None,
        "door_lag_max": float(lag[lag_mask].max()) if lag_mask.any() else None,
        "wrong_room": int(wrong.sum()),
        "stuck": int(stuck.sum()),
        "ending_lost": int(lost.sum()),
        "contacts_episode": int(c_ep.sum()),
        "contacts_settle": int(c_settle.sum()),
        "contacts_leader": int((c_ep + c_settle)[:, 0].sum()),
        "contact_free_seeds": int(((c_ep + c_settle).sum(1) == 0).sum()),
        "median_ed_avoid": med,
        "transitions_per_min": float(trans.mean()),
        "short_visits_per_min": float(brief.mean()),
        "column_lag": None if col is None else col.mean(0)[queue],
        "infeasible_slot_share": infeasible,
    }
    rows = []
    for b in range(B):  # report rows, after the run
        for k in range(N):
            sel = lag_mask[:, b, k]
            rows.append(
                {
                    "seed": b,
                    "follower": k,
                    "team_arrived": bool(arrived[b]),
                    "arrival_s": round(float(arrival[b] * dt), 1) if arrived[b] else "",
                    "leader_arrived": bool(leader_arrived[b]),
                    "end_slot_error_m": round(float(end_err[b, k]), 3),
                    **{
                        f"within_{s}m": round(float(shares[b, k, i]), 3)
                        for i, s in enumerate(SHARES)
                    },
                    "door_lag_mean_m": round(float(lag[sel, b, k].mean()), 3) if sel.any() else "",
                    "door_lag_max_m": round(float(lag[sel, b, k].max()), 3) if sel.any() else "",
                    "wrong_room": bool(wrong[b, k]),
                    "stuck": bool(stuck[b, k]),
                    "ends_in_O1F1": bool(lost[b, k]),
                    "contacts_episode": int(c_ep[b, k + 1]),
                    "contacts_settle": int(c_settle[b, k + 1]),
                    "leader_contacts": int(c_ep[b, 0] + c_settle[b, 0]),
                    "transitions_per_min": round(float(trans[b, k]), 2),
                    "short_visits_per_min": round(float(brief[b, k]), 2),
                    "column_lag_m": "" if col is None else round(float(col[b, k]), 3),
                }
            )
    return summary, rows


# ---------------------------------------------------------------------- targets
def _fmt(x: float | None, digits: int = 2) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _rows(scenario: str, s: dict[str, Any]) -> list[tuple[str, str, str, bool | None]]:
    """(metric, target, measured, met) rows of one run; met None: no target."""
    B, n_f = s["seeds"], s["seeds"] * s["followers"]
    need = int(np.ceil(0.9 * B))
    t = s["arrival_time"]
    sh = s["shares"]
    office, obst, corr = scenario == "office", scenario == "obstacles", scenario == "corridor"
    rows: list[tuple[str, str, str, bool | None]] = []
    if office:
        rows.append(
            (
                f"team arrivals ≤ {OFFICE_DEADLINE:.0f} s",
                f"≥ {need}/{B}",
                f"{s['team_arrivals_deadline']}/{B}",
                s["team_arrivals_deadline"] >= need,
            )
        )
    rows += [
        (
            "team arrivals",
            f"≥ {need}/{B}" if obst else "",
            f"{s['team_arrivals']}/{B}",
            s["team_arrivals"] >= need if obst else None,
        ),
        ("leader arrivals", "", f"{s['leader_arrivals']}/{B}", None),
        (
            "time to team arrival [s] (mean, min–max)",
            "",
            "–" if t is None else f"{t.mean():.0f} ({t.min():.0f}–{t.max():.0f})",
            None,
        ),
        (
            "slot error at the end [m], per follower",
            "",
            " / ".join(f"{e:.2f}" for e in s["end_slot_error"]),
            None,
        ),
        ("within 0.3 m of the slot", "", f"{100 * sh[0]:.0f} %", None),
        (
            "within 0.5 m of the slot",
            "≥ 60 %" if (office or obst) else "≥ 70 %" if corr else "",
            f"{100 * sh[1]:.0f} %",
            sh[1] >= (0.7 if corr else 0.6) if (office or obst or corr) else None,
        ),
        (
            "within 1.0 m of the slot",
            "≥ 85 %" if office else "",
            f"{100 * sh[2]:.0f} %",
            sh[2] >= 0.85 if office else None,
        ),
    ]
    if office:
        lag = s["door_lag_max"]
        rows += [
            (
                "door lag [m], mean / max",
                "max ≤ 2.0",
                f"{_fmt(s['door_lag_mean'])} / {_fmt(lag)}",
                None if lag is None else lag <= 2.0,
            ),
            ("wrong-room followers", "0", f"{s['wrong_room']}/{n_f}", s["wrong_room"] == 0),
            ("stuck followers", "0", f"{s['stuck']}/{n_f}", s["stuck"] == 0),
            ("followers ending in O1F1", "0", f"{s['ending_lost']}/{n_f}", s["ending_lost"] == 0),
        ]
    else:
        rows += [
            ("wrong-room followers", "", f"{s['wrong_room']}/{n_f}", None),
            ("stuck followers", "", f"{s['stuck']}/{n_f}", None),
            ("followers ending in O1F1", "", f"{s['ending_lost']}/{n_f}", None),
        ]
    total = s["contacts_episode"] + s["contacts_settle"]
    rows.append(
        (
            "contacts, episode + settle (leader's)",
            "0" if (office or obst) else "",
            f"{s['contacts_episode']} + {s['contacts_settle']} ({s['contacts_leader']})",
            total == 0 if (office or obst) else None,
        )
    )
    med = s["median_ed_avoid"]
    rows += [
        (
            "median abs(e_d) in O2F2/O3F2 [m]",
            "≤ 0.3" if office else "",
            _fmt(med),
            (med is None or med <= 0.3) if office else None,
        ),
        (
            "follower DES transitions / min",
            "≤ 6" if office else "",
            f"{s['transitions_per_min']:.1f}",
            s["transitions_per_min"] <= 6 if office else None,
        ),
        (
            "visits < 0.5 s / min",
            "≤ 0.5" if office else "",
            f"{s['short_visits_per_min']:.2f}",
            s["short_visits_per_min"] <= 0.5 if office else None,
        ),
        ("steps with no feasible slot", "", f"{100 * s['infeasible_slot_share']:.1f} %", None),
    ]
    if s["column_lag"] is not None:
        lag = s["column_lag"]
        ok = bool(np.all(np.abs(lag) <= 0.3))
        rows.append(
            (
                "lag per queue position [m]",
                "≤ 0.3 (column)",
                " / ".join(f"{x:.2f}" for x in lag),
                ok,
            )
        )
    return rows


_BETTER = {  # metric: +1 higher is better, -1 lower is better
    "team_arrivals": 1,
    "shares": 1,
    "door_lag_max": -1,
    "wrong_room": -1,
    "stuck": -1,
    "ending_lost": -1,
    "contacts_episode": -1,
    "contacts_settle": -1,
    "median_ed_avoid": -1,
    "transitions_per_min": -1,
    "short_visits_per_min": -1,
    "column_lag": -1,
}


def worse_than(dynamic: dict[str, Any], static: dict[str, Any]) -> list[str]:
    """Metrics on which the dynamic form's run is worse than the static one's."""
    worse = []
    for key, sign in _BETTER.items():
        a, b = dynamic[key], static[key]
        if a is None or b is None:
            continue
        a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
        if key == "shares":  # the 0.5 m and 1.0 m shares carry targets
            a, b = a[1:], b[1:]
        if key == "column_lag":  # on either side of the slot
            a, b = np.abs(a), np.abs(b)
        if np.any(sign * (a - b) < -1e-9):
            worse.append(key)
    return worse


def map_table(scenario: str, runs: list[tuple[str, str, dict[str, Any]]]) -> str:
    """Markdown table of one map: metric rows, target, one column per (formation, form)."""
    columns = [f"{f} ({form})" for f, form, _ in runs]
    per = [_rows(scenario, s) for _, _, s in runs]
    lines = [
        "| metric | target | " + " | ".join(columns) + " |",
        "|---|---|" + "---|" * len(columns),
    ]
    order: dict[str, str] = {}  # metric -> target, in the order first met
    for rows in per:
        for metric, target, _, _ in rows:
            order.setdefault(metric, target)
    cells_of = [{m: (v, met) for m, _, v, met in rows} for rows in per]
    for metric, target in order.items():  # a metric some runs lack (column lag): "–" there
        cells = []
        for cells_by in cells_of:
            value, met = cells_by.get(metric, ("–", None))
            cells.append(value if met is None else f"{value} {'met' if met else '**not met**'}")
        lines.append(f"| {metric} | {target or '–'} | " + " | ".join(cells) + " |")
    forms = {form for _, form, _ in runs}
    if forms == {"static", "dynamic"}:
        cells = []
        for f, form, s in runs:
            static = next(x for g, fm, x in runs if g == f and fm == "static")
            bad = worse_than(s, static) if form == "dynamic" else []
            cells.append(
                "–"
                if form == "static"
                else ("met" if not bad else "**not met**: " + ", ".join(bad))
            )
        lines.append(
            "| dynamic no worse than static | all of the above | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------- figures
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def _draw_map(ax: Any, world: Any, circles: NDArray) -> None:
    from matplotlib.patches import Circle

    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], "k-", lw=1.5)
    for x1, y1, x2, y2 in world.doors:
        ax.plot([x1, x2], [y1, y2], ":", color="0.6", lw=1)
    for cx, cy, cr in circles:
        ax.add_patch(Circle((cx, cy), cr, color="0.35"))
    if world.goal is not None:
        ax.plot(*world.goal, "*", color="gold", ms=14, mec="k", zorder=5)
    ax.set_aspect("equal")


def plot_map(
    scenario: str, world: Any, runs: list[tuple[str, str, Trace]], out: pathlib.Path
) -> list[pathlib.Path]:
    """Paths with end positions and feasible slots, slot-error traces, DES states (world 0)."""
    plt = report.pyplot()
    files = []
    n = len(runs)
    cols = min(n, 2 if scenario != "corridor" else 1)
    rows = int(np.ceil(n / cols))
    wide = scenario == "corridor"
    fig, axes = plt.subplots(
        rows, cols, figsize=(12 if wide else 6 * cols, (2.6 if wide else 4.8) * rows), squeeze=False
    )
    for ax, (name, form, tr) in zip(axes.ravel(), runs):
        arrival, _, _, end = windows(tr.team_arrived, tr.t_max, tr.settle)
        e = int(end[0])
        _draw_map(ax, world, tr.circles[0])
        p = tr.pose[: e + 1, 0]
        ax.plot(p[:, 0, 0], p[:, 0, 1], "r-", lw=2, label="leader")
        ax.plot(*p[-1, 0, :2], "ro", ms=7)
        for k in range(p.shape[1] - 1):
            c = _COLORS[k % len(_COLORS)]
            ax.plot(p[:, k + 1, 0], p[:, k + 1, 1], "-", color=c, lw=1, label=f"follower {k + 1}")
            ax.plot(*p[-1, k + 1, :2], "o", color=c, ms=6, mec="k")
            ax.plot(*tr.slot_xy[e, 0, k], "x", color=c, ms=9, mew=2)
        state = (
            f"team arrived at {arrival[0] * tr.dt:.0f} s" if arrival[0] >= 0 else "no team arrival"
        )
        ax.set_title(f"{name} ({form}), seed 0: {state}", fontsize=9)
        for extra in axes.ravel()[n:]:
            extra.set_visible(False)
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{scenario}: paths, end positions (o) and feasible slots at the end (x)")
    fig.tight_layout()
    files.append(out / f"nav_{scenario}_paths.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n), squeeze=False, sharex=True)
    for ax, (name, form, tr) in zip(axes[:, 0], runs):
        arrival, _, _, end = windows(tr.team_arrived, tr.t_max, tr.settle)
        t = np.arange(int(end[0]) + 1) * tr.dt
        for k in range(tr.slot_error.shape[2]):
            ax.plot(
                t,
                tr.slot_error[: len(t), 0, k],
                lw=1,
                color=_COLORS[k % len(_COLORS)],
                label=f"follower {k + 1}",
            )
        ax.axhline(0.5, color="0.5", ls=":", lw=1)
        if arrival[0] >= 0:
            ax.axvline(arrival[0] * tr.dt, color="k", ls="--", lw=1)
        ax.set_ylabel("slot error [m]")
        ax.set_title(f"{name} ({form}), seed 0", fontsize=9)
    axes[0, 0].legend(fontsize=7, ncol=6)
    axes[-1, 0].set_xlabel("t [s] (dashed: team arrival)")
    fig.tight_layout()
    files.append(out / f"nav_{scenario}_errors.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)

    n_rob = runs[0][2].follower_state.shape[2] + 1
    fig, axes = plt.subplots(n_rob, n, figsize=(4.2 * n, 1.3 * n_rob), squeeze=False, sharex="col")
    for j, (name, form, tr) in enumerate(runs):
        _, _, _, end = windows(tr.team_arrived, tr.t_max, tr.settle)
        t = np.arange(int(end[0]) + 1) * tr.dt
        series = [(tr.leader_state[: len(t), 0], tr.leader_names, "r", "leader")]
        series += [
            (
                tr.follower_state[: len(t), 0, k],
                tr.follower_names,
                _COLORS[k % len(_COLORS)],
                f"f{k + 1}",
            )
            for k in range(n_rob - 1)
        ]
        for i, (codes, labels, color, who) in enumerate(series):
            ax = axes[i, j]
            ax.step(t, codes, where="post", color=color, lw=1)
            ax.set_yticks(range(len(labels)), labels, fontsize=6)
            if j == 0:
                ax.set_ylabel(who)
        axes[0, j].set_title(f"{name} ({form}), seed 0", fontsize=9)
        axes[-1, j].set_xlabel("t [s]")
    fig.tight_layout()
    files.append(out / f"nav_{scenario}_des.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    return files


# ---------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--maps", nargs="+", default=list(FORMATIONS), choices=list(FORMATIONS), help="maps to run"
    )
    parser.add_argument(
        "--formations",
        nargs="+",
        default=None,
        help="formations on every map (default: office line/wedge/diamond/triangle, corridor "
        "all five, obstacles its default)",
    )
    parser.add_argument("--seeds", type=int, default=20, help="worlds per run (default: 20)")
    parser.add_argument(
        "--base-seed",
        type=int,
        default=0,
        help="seed of world 0, b gets base + b (held-out: e.g. 1000)",
    )
    parser.add_argument(
        "--n-followers", type=int, default=4, help="followers on office and corridor (default: 4)"
    )
    parser.add_argument(
        "--form",
        nargs="+",
        choices=("static", "dynamic"),
        default=["static"],
        help="followers' extended controllers, Eq. 5.6/5.8 or 5.10/5.12; both: compared",
    )
    parser.add_argument("--leader-info", choices=("measured", "communicated"), default="measured")
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="arrival deadline (default: the map's episode length)",
    )
    parser.add_argument(
        "--settle-seconds", type=float, default=60.0, help="stepping on after team arrival"
    )
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/navigation"))
    parser.add_argument("--quick", action="store_true", help="3 seeds, one formation per map")
    parser.add_argument("--no-gif", action="store_true", help="skip the GIFs")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {args.seeds}")
    plan = {m: list(args.formations or FORMATIONS[m]) for m in args.maps}
    if args.quick:
        args.seeds = min(args.seeds, 3)
        plan = {
            m: plan[m][:1]
            if args.formations
            else [{"office": "wedge", "corridor": "column"}.get(m)]
            for m in plan
        }
    from tqdm import tqdm

    from formation_env.config import FormationConfig
    from formation_env.gif import save_gif

    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    csv_rows: list[dict[str, Any]] = []
    sections: list[str] = []
    gifs: list[pathlib.Path] = []
    drawn: list[tuple[str, Any, list[tuple[str, str, Trace]]]] = []  # world 0 of each run

    def steps(scenario: str) -> int:  # deadline + settle of one run [steps]
        cfg = FormationConfig(scenario=scenario)
        limit = cfg.episode_cycles * cfg.dt if args.max_seconds is None else args.max_seconds
        return round(limit / cfg.dt) + round(args.settle_seconds / cfg.dt)

    total = sum(len(f) * len(args.form) * steps(m) for m, f in plan.items())
    with tqdm(total=total, desc="navigation", unit="step", disable=args.no_progress) as bar:
        for scenario, formations in plan.items():
            summaries: list[tuple[str, str, dict[str, Any]]] = []
            firsts: list[tuple[str, str, Trace]] = []
            n_f = None if scenario == "obstacles" else args.n_followers
            world = None
            for shape in formations:
                for form in args.form:
                    gif = 5 if (not args.no_gif and not firsts) else 0
                    trace, world, frames = run(
                        scenario,
                        shape,
                        seeds=args.seeds,
                        base_seed=args.base_seed,
                        n_followers=n_f,
                        form=form,
                        leader_info=args.leader_info,
                        max_seconds=args.max_seconds,
                        settle_seconds=args.settle_seconds,
                        progress=bar,
                        gif_every=gif,
                    )
                    name = shape or world.default_formation
                    if frames:
                        gifs.append(save_gif(frames, args.out / f"nav_{scenario}.gif", fps=20))
                    radius = FormationConfig(scenario=scenario).robot.radius
                    summary, rows = summarize(trace, world, radius, column=name == "column")
                    for r in rows:
                        r["seed"] += args.base_seed
                        csv_rows.append({"map": scenario, "formation": name, "form": form, **r})
                    summaries.append((name, form, summary))
                    firsts.append((name, form, first_world(trace)))
            assert world is not None
            drawn.append((scenario, world, firsts))
            tr = firsts[0][2]
            head = (
                f"## {scenario} ({summaries[0][2]['followers']} followers, {args.seeds} seeds "
                f"from {args.base_seed}, leader info {args.leader_info}, deadline "
                f"{tr.t_max * tr.dt:.0f} s, settle {args.settle_seconds:.0f} s)"
            )
            sections.append(head + "\n\n" + map_table(scenario, summaries))

    def files(out: pathlib.Path) -> list[pathlib.Path]:
        keys = list(csv_rows[0])
        table = report.write_csv(
            out / "navigation.csv", keys, ([r[k] for k in keys] for r in csv_rows)
        )
        return [table, *gifs]

    def plots(out: pathlib.Path) -> list[pathlib.Path]:
        return [f for scenario, world, runs in drawn for f in plot_map(scenario, world, runs, out)]

    command = " ".join(
        ["python -m baselines.navigation", *(sys.argv[1:] if argv is None else argv)]
    )
    header = (
        "# Chapter 5 navigation: the team, not the leader\n\n"
        f"`{command}`: measured values beside the targets; the figures show seed 0.\n"
    )
    report.publish(
        args, "navigation.md", header, "\n\n".join(sections) + "\n", t0=t0, files=files, plots=plots
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
