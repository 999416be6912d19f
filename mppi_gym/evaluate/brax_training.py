"""What ``scripts/train_brax.py`` reads from its command line and writes into its report,
beside the training itself (:mod:`mppi_gym.agents.brax_ppo`)."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["layer_sizes", "shaped_reward_weights", "steps_per_s_after_compile", "weight_item"]


def layer_sizes(text: str) -> tuple[int, ...]:
    """An argparse type: hidden-layer sizes such as ``64,64``."""
    try:
        sizes = tuple(int(n) for n in text.split(",") if n.strip())
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"expected layer sizes like 64,64, got {text!r}")
    return sizes


def weight_item(text: str) -> tuple[str, float]:
    """An argparse type: one ``KEY=NUMBER`` reward weight."""
    key, sep, value = text.partition("=")
    try:
        if not sep or not key.isidentifier():
            raise ValueError
        return key, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected KEY=NUMBER, got {text!r}") from None


def shaped_reward_weights(env_id: str, overrides: Mapping[str, float], gamma: float) -> Any:
    """The task's shaped-reward weights (as the SB3 baselines train on them) with
    ``overrides`` and the potential's discount ``gamma`` over them.

    Raises:
        ValueError: a weight the task does not have, or a value its weights refuse.
    """
    import gymnasium as gym

    import mppi_gym  # noqa: F401 - registers the ids

    world: Any = gym.make(env_id, reward="shaped")
    weights = world.unwrapped.reward_weights
    world.close()
    names = {f.name for f in dataclasses.fields(weights)} - {"gamma"}
    if set(overrides) - names:
        raise ValueError(f"unknown shaped-reward weights {sorted(set(overrides) - names)} for "
                         f"{env_id}; its weights: {sorted(names)}")
    return dataclasses.replace(weights, **overrides, gamma=gamma)


def steps_per_s_after_compile(progress: Sequence[Mapping[str, Any]]) -> float | None:
    """Training steps per second after the first evaluation (compilation and the step-0
    evaluation left out); None where the progress has no later point."""
    later = [r for r in progress if r["step"] > 0]
    if not (later and progress and later[-1]["wall_s"] > progress[0]["wall_s"]):
        return None
    return ((later[-1]["step"] - progress[0]["step"])
            / (later[-1]["wall_s"] - progress[0]["wall_s"]))
