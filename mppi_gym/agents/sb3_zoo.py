"""rl-zoo3's published hyperparameters, as :func:`mppi_gym.agents.sb3_training.train` uses them.

Each :class:`ZooEntry` is one entry of rl-zoo3 2.9.2's hyperparameter files for a task like
ours, with what was left out of it; every training report names its entry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

__all__ = ["DEFAULT_ENTRIES", "ZOO_ENTRIES", "ZooEntry", "zoo_entry"]


@dataclasses.dataclass(frozen=True)
class ZooEntry:
    """One entry of rl-zoo3's hyperparameter files, as this package uses it.

    Attributes:
        algo: the algorithm (:data:`~mppi_gym.agents.baselines.ALGORITHMS`).
        source: the file and entry in rl-zoo3 2.9.2, and what was left out of it.
        kwargs: the algorithm's constructor arguments (``policy_kwargs`` included).
        norm_obs, norm_reward: ``VecNormalize`` of observations / rewards (rl-zoo3's
            ``normalize``; observations are always normalised here).
    """

    algo: str
    source: str
    kwargs: Mapping[str, Any]
    norm_obs: bool = True
    norm_reward: bool = False


_HER = ("; HerReplayBuffer and MultiInputPolicy left out (the observation is a flat Box, not a "
        "GoalEnv dict)")
ZOO_ENTRIES: dict[str, ZooEntry] = {
    # Reaching a goal with a small MLP: the zoo's FetchReach / PandaReach (panda-gym) settings.
    "SAC:FetchReach-v1": ZooEntry(
        "SAC", "rl-zoo3 2.9.2 hyperparams/sac.yml FetchReach-v1" + _HER,
        {"buffer_size": 1_000_000, "ent_coef": "auto", "batch_size": 256, "gamma": 0.95,
         "learning_rate": 1e-3, "learning_starts": 1000,
         "policy_kwargs": {"net_arch": [64, 64]}}, True, True),
    "TQC:PandaReach-v1": ZooEntry(
        "TQC", "rl-zoo3 2.9.2 hyperparams/tqc.yml PandaReach-v1" + _HER,
        {"buffer_size": 1_000_000, "ent_coef": "auto", "batch_size": 256, "gamma": 0.95,
         "learning_rate": 1e-3, "learning_starts": 1000,
         "policy_kwargs": {"net_arch": [64, 64], "n_critics": 1}}, True, True),
    # The zoo's MuJoCo locomotion defaults: SB3's defaults plus these.
    "SAC:HalfCheetah-v4": ZooEntry(
        "SAC", "rl-zoo3 2.9.2 hyperparams/sac.yml HalfCheetah-v4 (&mujoco-defaults); "
        "observations normalised (the entry does not normalise)", {"learning_starts": 10_000}),
    "TQC:HalfCheetah-v4": ZooEntry(
        "TQC", "rl-zoo3 2.9.2 hyperparams/tqc.yml HalfCheetah-v4 (&mujoco-defaults); "
        "observations normalised (the entry does not normalise)", {"learning_starts": 10_000}),
    "PPO:Ant-v4": ZooEntry(
        "PPO", "rl-zoo3 2.9.2 hyperparams/ppo.yml Ant-v4 (&mujoco-defaults: normalize true, "
        "SB3's defaults)", {}, True, True),
}
DEFAULT_ENTRIES = {"SAC": "SAC:FetchReach-v1", "TQC": "TQC:PandaReach-v1", "PPO": "PPO:Ant-v4"}


def zoo_entry(algo: str, name: str | None = None) -> ZooEntry:
    """The entry ``name`` (``"ALGO:ENV"`` or ``"ENV"``) of :data:`ZOO_ENTRIES` for ``algo``, or
    the algorithm's default entry; a ValueError naming the entries there are."""
    if name is None:
        if algo not in DEFAULT_ENTRIES:
            raise ValueError(f"no rl-zoo3 entry for {algo}; entries: {', '.join(ZOO_ENTRIES)}")
        return ZOO_ENTRIES[DEFAULT_ENTRIES[algo]]
    key = name if ":" in name else f"{algo}:{name}"
    if key not in ZOO_ENTRIES or ZOO_ENTRIES[key].algo != algo:
        raise ValueError(f"no rl-zoo3 entry {name!r} for {algo}; entries: "
                         f"{', '.join(k for k in ZOO_ENTRIES if k.startswith(algo + ':'))}")
    return ZOO_ENTRIES[key]
