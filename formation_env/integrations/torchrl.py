"""A batched TorchRL env over :class:`~formation_env.FormationVectorEnv`, and a saved
TorchRL policy acting like an expert.

B worlds × N followers are one TorchRL env of ``batch_size=(B,)`` with one agent group,
``"followers"`` (VMAS's layout): one ``step`` advances every world in one numpy call.
The keys (shapes for B worlds, N followers, F policy inputs, R robots):

=================================  ============  ==========================================
key                                shape         what
=================================  ============  ==========================================
``("followers", "observation")``   (B, N, F)     the policy's inputs: the env's own fields
                                                 through the SB3 bridge's transforms
                                                 (:class:`~formation_env.integrations.sb3.FieldSelection`
                                                 and fixed scales, ``obs_norm``)
``("followers", "action")``        (B, N, 2)     in [-1, 1] (scaled inside to v, ω)
``("followers", "reward")``        (B, N, 1)     each follower's reward
``("followers", "done")`` …        (B, N, 1)     ``done``, ``terminated``, ``truncated``
``"done"`` …                       (B, 1)        the world's episode ended (all agents end
                                                 together)
``"state"``                        (B, 5 R)      :meth:`FormationVectorEnv.state`:
                                                 ``[x, y, θ, v, ω]`` of every robot, the
                                                 leader first [m, m, rad, m/s, rad/s]
=================================  ============  ==========================================

Worlds reset alone. The vector env resets a finished world at once; this env returns
that world's last observation in ``next`` (as TorchRL expects) and hands out its new
first observation when the collector asks for the partial reset (``"_reset"``), so
rollouts and GAE see every episode end. ``set_seed(s)`` seeds the next full reset:
world b gets ``s + b``, as :meth:`FormationVectorEnv.reset` does; later full resets
continue from ``s + B``.

>>> from formation_env.integrations.torchrl import torchrl_env
>>> from formation_env.tasks import get_task
>>> env = torchrl_env(4, fields=["slot_ego", "velocity"], **get_task("keep").env_config())
>>> env.batch_size, env.observation_spec["followers", "observation"].shape
(torch.Size([4]), torch.Size([4, 5, 4]))
>>> td = env.rollout(5)
>>> tuple(td["next", "followers", "reward"].shape), tuple(td["state"].shape)
((4, 5, 5, 1), (4, 5, 30))

TorchRL's own ``PettingZooWrapper`` also runs the env unchanged, one world per wrapper
(``tests/formation_env/integrations/test_torchrl.py``). This env exists because it
steps B worlds in one numpy call: on ``keep``, 32 worlds give about 60× the env-steps
per second of one wrapped world (README, Benchmark).

``torchrl`` and ``tensordict`` are optional dependencies: ``pip install "formation-env[rl]"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_env.integrations import missing_library

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.data import Bounded, Composite, Unbounded
    from torchrl.data import Categorical as _Binary
    from torchrl.envs import EnvBase
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise missing_library(__name__, "torchrl and tensordict", "rl") from exc

from formation_env.config import FormationConfig
from formation_env.integrations.features import check_vector_env, policy_transform

__all__ = [
    "GROUP",
    "FormationTorchRLEnv",
    "TorchRLPolicy",
    "load_checkpoint",
    "make_actor",
    "save_checkpoint",
    "torchrl_env",
]

#: The agent group of the followers.
GROUP = "followers"
_OBS = (GROUP, "observation")
_ACTION = (GROUP, "action")


class FormationTorchRLEnv(EnvBase):
    """B formation worlds as one TorchRL env, the followers one agent group.

    Args:
        venv: A :class:`~formation_env.FormationVectorEnv` whose agents are followers
            only (a scripted leader), or an estimator wrapper around one.
        fields: The observation fields the policy sees (``obs_layout`` names,
            :class:`~formation_env.integrations.sb3.FieldSelection`); None for all.
        obs_norm: A fixed input normalisation ``{"mean", "var", "clip", "epsilon"}``
            (:class:`~formation_env.integrations.sb3.NormalizedTransform`); None for none.
        device: Torch device of the tensors.

    Raises:
        ValueError: ``venv`` is not a vector env, its agents include a learning leader,
            or a bad ``fields``/``obs_norm``.
    """

    def __init__(
        self,
        venv: Any,
        *,
        fields: Sequence[str] | None = None,
        obs_norm: dict[str, Any] | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        check_vector_env(venv, ("num_envs", "num_agents", "obs_layout", "agents", "state"))
        if any(not a.startswith("follower_") for a in venv.agents):
            raise ValueError(
                f"the {GROUP!r} group holds followers only; got agents {list(venv.agents)} "
                "(use a scripted leader: leader=<profile or expert name>)"
            )
        self.venv = venv
        self.B, self.N = int(venv.num_envs), int(venv.num_agents)
        self.transform = policy_transform("raw", venv, obs_norm, fields)
        self.fields = None if fields is None else list(fields)
        self.obs_norm = obs_norm
        super().__init__(batch_size=torch.Size([self.B]), device=device)
        self._make_specs()
        self._seed: int | None = None
        self._pending: NDArray | None = None  # obs after the vector env's auto-reset
        self._ended = np.zeros(self.B, dtype=bool)  # worlds whose new episode awaits _reset

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, N = self.B, self.N
        F = int(self.transform.space.shape[0])
        S = int(np.asarray(self.venv.state()).shape[-1])
        space = self.transform.space
        low = torch.as_tensor(np.broadcast_to(space.low, (B, N, F)).copy())
        high = torch.as_tensor(np.broadcast_to(space.high, (B, N, F)).copy())
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {"observation": Bounded(low, high, (B, N, F), dtype=torch.float32)},
                    shape=(B, N),
                ),
                "state": Unbounded((B, S), dtype=torch.float32),
            },
            shape=(B,),
        )
        self.action_spec = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, (B, N, 2))}, shape=(B, N))},
            shape=(B,),
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((B, N, 1))}, shape=(B, N))}, shape=(B,)
        )
        flags = ("done", "terminated", "truncated")
        self.done_spec = Composite(
            {
                **{k: _Binary(2, (B, 1), dtype=torch.bool) for k in flags},
                GROUP: Composite(
                    {k: _Binary(2, (B, N, 1), dtype=torch.bool) for k in flags}, shape=(B, N)
                ),
            },
            shape=(B,),
        )

    # ------------------------------------------------------------------ stepping
    def _set_seed(self, seed: int | None) -> int | None:
        """Seed the next full reset (world b: ``seed + b``); returns ``seed + B``."""
        if seed is None:
            self._seed = None
            return None
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an int >= 0 or None, got {seed!r}")
        self._seed = int(seed)
        return self._seed + self.B

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = self._reset_mask(tensordict)
        everyone = mask is None or bool(mask.all())
        running = np.zeros(self.B, dtype=bool) if mask is None else mask & ~self._ended
        if mask is not None and self._pending is not None and not running.any():
            obs = self._pending  # the vector env reset the ended worlds already
            self._ended &= ~mask
        elif not everyone:
            raise ValueError(
                f"worlds {np.flatnonzero(running)[:8].tolist()} asked for a reset have not "
                "ended; only ended worlds reset alone (reset all worlds with no '_reset' key)"
            )
        else:
            obs, _ = self.venv.reset(seed=self._seed)
            if self._seed is not None:
                self._seed += self.B
            self._ended[:] = False
        self._pending = obs
        zeros = torch.zeros((self.B, 1), dtype=torch.bool, device=self.device)
        return self._out(obs, zeros, zeros, reward=None)

    def _reset_mask(self, tensordict: TensorDictBase | None) -> NDArray[np.bool_] | None:
        if tensordict is None:
            return None
        for key in ("_reset", (GROUP, "_reset")):
            r = tensordict.get(key, None)
            if r is not None:
                arr = r.detach().cpu().numpy().astype(bool).reshape(self.B, -1)
                return np.asarray(arr.any(axis=1))
        return None

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        act = tensordict.get(_ACTION).detach().cpu().numpy().astype(np.float64)
        obs, rew, term, trunc, infos = self.venv.step(act)
        done = np.asarray(infos["done"], dtype=bool)
        self._pending = obs
        self._ended |= done
        last = np.asarray(infos["final_obs"]) if done.any() else obs
        t = torch.as_tensor(np.asarray(term)[:, :1], device=self.device)
        u = torch.as_tensor(np.asarray(trunc)[:, :1], device=self.device)
        return self._out(last, t, u, reward=np.asarray(rew, dtype=np.float32))

    def _out(
        self, obs: NDArray, term: torch.Tensor, trunc: torch.Tensor, reward: NDArray | None
    ) -> TensorDictBase:
        B, N, dev = self.B, self.N, self.device
        done = term | trunc
        group: dict[str, torch.Tensor] = {
            "observation": torch.as_tensor(self.transform(obs), device=dev),
            "done": done[:, None].expand(B, N, 1).clone(),
            "terminated": term[:, None].expand(B, N, 1).clone(),
            "truncated": trunc[:, None].expand(B, N, 1).clone(),
        }
        if reward is not None:
            group["reward"] = torch.as_tensor(reward, device=dev).reshape(B, N, 1)
        state = torch.as_tensor(np.asarray(self.venv.state(), dtype=np.float32), device=dev)
        return TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(B, N), device=dev),
                "state": state,
                "done": done,
                "terminated": term,
                "truncated": trunc,
            },
            batch_size=(B,),
            device=dev,
        )

    def _close(self, raise_if_closed: bool = True) -> None:
        self.venv.close()


def torchrl_env(
    num_worlds: int = 16,
    config: FormationConfig | None = None,
    *,
    fields: Sequence[str] | None = None,
    obs_norm: dict[str, Any] | None = None,
    estimator: str | None = None,
    device: str = "cpu",
    **overrides: Any,
) -> FormationTorchRLEnv:
    """Build the TorchRL env: ``num_worlds`` worlds, the followers one group.

    Args:
        num_worlds: B, worlds stepped together.
        config: Base scenario; ``overrides`` (FormationConfig fields) apply on top.
        fields: The observation fields the policy sees; None for all.
        obs_norm: A fixed input normalisation (``{"mean", "var", "clip", "epsilon"}``).
        estimator: A filter name (e.g. ``"ekf"``) to add ``leader_estimate`` through
            ``estimators.VectorLeaderStateEstimator``; None for none.
        device: Torch device.
        **overrides: FormationConfig fields.

    Raises:
        ValueError: ``num_worlds`` is not an int >= 1, or a bad config.
    """
    from formation_env.vector import FormationVectorEnv

    if not isinstance(num_worlds, int) or isinstance(num_worlds, bool) or num_worlds < 1:
        raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
    venv: Any = FormationVectorEnv(num_worlds, config, **overrides)
    if estimator is not None:
        from estimators.wrappers import VectorLeaderStateEstimator

        venv = VectorLeaderStateEstimator(venv, filter=estimator)
    return FormationTorchRLEnv(venv, fields=fields, obs_norm=obs_norm, device=device)


# ---------------------------------------------------------------------- the policy
def make_actor(
    n_agents: int,
    n_inputs: int,
    net: Sequence[int] = (64, 64),
    *,
    share_params: bool = True,
    init_scale: float = 1.0,
) -> ProbabilisticActor:
    """TorchRL's multi-agent PPO policy: a :class:`MultiAgentMLP` (``centralised=False``)
    giving loc and scale of a ``TanhNormal`` on [-1, 1]² per follower; the scale is a
    softplus biased to ``init_scale`` at zero input (the initial exploration).

    It reads ``("followers", "observation")`` (…, N, F) and writes
    ``("followers", "action")`` and its ``("followers", "action_log_prob")``.
    """
    body = nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=n_inputs,
            n_agent_outputs=4,
            n_agents=n_agents,
            centralised=False,
            share_params=share_params,
            depth=len(net),
            num_cells=list(net),
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(scale_mapping=f"biased_softplus_{float(init_scale)}"),
    )
    module = TensorDictModule(body, in_keys=[_OBS], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
    return ProbabilisticActor(
        module,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[_ACTION],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )


def save_checkpoint(path: str | Path, actor: ProbabilisticActor, meta: dict[str, Any]) -> Path:
    """Save ``actor``'s weights with ``meta`` (``n_agents``, ``n_inputs``, ``net``,
    ``share_params``, ``fields``, ``obs_norm``, ``estimator`` and anything else
    JSON-like) to one ``.pt`` file.

    Raises:
        ValueError: ``meta`` lacks a key :func:`load_checkpoint` needs.
    """
    need = ("n_agents", "n_inputs", "net", "share_params", "fields", "obs_norm")
    missing = [k for k in need if k not in meta]
    if missing:
        raise ValueError(f"meta must hold {list(need)}, missing {missing}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"meta": dict(meta), "actor": actor.state_dict()}, p)
    return p


def load_checkpoint(path: str | Path) -> tuple[ProbabilisticActor, dict[str, Any]]:
    """The actor and metadata saved by :func:`save_checkpoint`.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not such a checkpoint.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no TorchRL checkpoint {p}")
    data = torch.load(p, map_location="cpu", weights_only=False)
    if not isinstance(data, dict) or "meta" not in data or "actor" not in data:
        raise ValueError(
            f"{p} is not a checkpoint of formation_env.integrations.torchrl.save_checkpoint "
            "(a dict with 'meta' and 'actor')"
        )
    meta = data["meta"]
    actor = make_actor(
        meta["n_agents"],
        meta["n_inputs"],
        meta["net"],
        share_params=meta["share_params"],
        init_scale=meta.get("init_scale", 1.0),
    )
    actor.load_state_dict(data["actor"])
    return actor, meta


class TorchRLPolicy:
    """A TorchRL actor acting on a vector env like an expert (``act_batch``).

    Args:
        actor: A policy of :func:`make_actor`.
        transform: The observation transform it was trained with (the env's
            ``FormationTorchRLEnv.transform``).
        deterministic: Use the distribution's mode (True) or sample.
    """

    def __init__(self, actor: ProbabilisticActor, transform: Any, *, deterministic: bool = True):
        self.actor = actor
        self.transform = transform
        self.deterministic = deterministic

    @classmethod
    def load(cls, path: str | Path, env: Any, *, deterministic: bool = True) -> TorchRLPolicy:
        """Load a :func:`save_checkpoint` file for ``env``'s observation layout.

        Raises:
            FileNotFoundError: no file at ``path``.
            ValueError: not a checkpoint, or its inputs do not fit ``env``.
        """
        actor, meta = load_checkpoint(path)
        transform = policy_transform("raw", env, meta.get("obs_norm"), meta.get("fields"))
        F = int(transform.space.shape[0])
        if F != meta["n_inputs"] or int(env.num_agents) != meta["n_agents"]:
            raise ValueError(
                f"checkpoint {path} takes {meta['n_agents']} followers × {meta['n_inputs']} "
                f"inputs; this env gives {env.num_agents} × {F} (another task?)"
            )
        return cls(actor, transform, deterministic=deterministic)

    def reset(self) -> None:
        """Stateless (an MLP); present for the expert interface."""

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """Actions for obs (B, A, D) → (B, A, 2) float32 in [-1, 1]."""
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = np.asarray(obs)
        x = torch.as_tensor(self.transform(obs))
        td = TensorDict({_OBS: x}, batch_size=x.shape[:1])
        mode = ExplorationType.DETERMINISTIC if self.deterministic else ExplorationType.RANDOM
        with torch.no_grad(), set_exploration_type(mode):
            act = self.actor(td).get(_ACTION)
        return np.clip(act.numpy(), -1.0, 1.0).astype(np.float32)
