"""What the two SB3 vector envs share: seeds, episode statistics, sub-env indices."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EpisodeStats", "base_seed", "sub_env_indices"]


def base_seed(seed: int | None) -> int:
    """The base seed of ``VecEnv.seed(seed)``: ``seed`` itself, or one from OS entropy
    (no global RNG) for None.

    Raises:
        ValueError: ``seed`` is not an int or None.
    """
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1)[0])
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"seed must be an int or None, got {seed!r}")
    return int(seed)


def sub_env_indices(indices: Any, num_envs: int) -> list[int]:
    """SB3's ``indices`` argument (None, an int or a sequence) as a list of ints."""
    if indices is None:
        return list(range(num_envs))
    if isinstance(indices, (int, np.integer)):
        return [int(indices)]
    return [int(i) for i in indices]


class EpisodeStats:
    """Return and length of every sub-env's running episode, as SB3's ``Monitor`` logs
    them (``infos[i]["episode"] = {"r", "l", "t"}`` at each episode's end).

    Args:
        num_envs: Sub-envs.
    """

    def __init__(self, num_envs: int) -> None:
        self.ret = np.zeros(num_envs)
        self.length = np.zeros(num_envs, dtype=np.int64)
        self.t0 = time.perf_counter()

    def clear(self) -> None:
        """Every episode starts anew (a reset)."""
        self.ret[:] = 0.0
        self.length[:] = 0

    def add(self, rewards: NDArray) -> None:
        """One step's rewards, shape (num_envs,)."""
        self.ret += rewards
        self.length += 1

    def finish(self, dones: NDArray[np.bool_]) -> dict[int, dict[str, Any]]:
        """The ``episode`` entry of each ended sub-env; their statistics restart."""
        now = round(time.perf_counter() - self.t0, 6)
        ended = {
            int(i): {"r": float(self.ret[i]), "l": int(self.length[i]), "t": now}
            for i in np.flatnonzero(dones)
        }
        self.ret[dones] = 0.0
        self.length[dones] = 0
        return ended
