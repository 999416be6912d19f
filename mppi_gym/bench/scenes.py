"""Benchmark scenes: models to roll out, a start state and the step counts.

The built-in scene is a 7-DOF capsule arm pushing a box (``assets/bench/capsule_arm_push.xml``);
any MJCF file can be benchmarked as well (:func:`file_scene`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from mppi_gym.engines import State

PUSH_ASSET = Path(__file__).resolve().parents[1] / "assets" / "bench" / "capsule_arm_push.xml"
PUSH_TIMESTEP, PUSH_SUBSTEPS, PUSH_HORIZON = 0.02, 2, 8

Cone = Literal["elliptic", "pyramidal"]
CONES: dict[str, mujoco.mjtCone] = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
                                    "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


@dataclasses.dataclass
class Scene:
    """Models to roll out and where from.

    Attributes:
        name: the rows' scene name, e.g. ``push[elliptic]``.
        variants: V >= 1 compiled models of one size signature; rollout k uses k mod V.
        state: the start state of every rollout (qpos (nq,), qvel (nv,)).
        horizon: T control steps per rollout.
        substeps: physics steps per control step.
        source: the model file (or where the scene is defined).
    """

    name: str
    variants: list[mujoco.MjModel]
    state: State
    horizon: int
    substeps: int
    source: str

    @property
    def model(self) -> mujoco.MjModel:
        """Variant 0, the nominal model."""
        return self.variants[0]


def push_spec(cone: Cone = "elliptic") -> mujoco.MjSpec:
    """The capsule-arm push scene's spec with the friction cone ``cone``.

    Elliptic by default: MuJoCo C and MuJoCo Warp may pick other tangent frames for a contact,
    which changes pyramidal friction but not elliptic friction (see the asset's comment).
    """
    if cone not in CONES:
        raise ValueError(f"cone must be one of {', '.join(CONES)}, got {cone!r}")
    spec = mujoco.MjSpec.from_file(str(PUSH_ASSET))
    spec.option.cone = CONES[cone]
    return spec


def push_scene(num_variants: int = 4, seed: int = 0, cone: Cone = "elliptic") -> Scene:
    """The arm-and-box scene, T = 8 control steps of 2 x 0.02 s, from its ``start`` keyframe.

    Variant 0 is the nominal model; the others scale link2's density, the box's mass and its
    sliding friction by factors drawn uniformly from [0.7, 1.3] (``seed``).
    """
    if num_variants < 1:
        raise ValueError(f"the push scene needs at least 1 variant, got {num_variants}")
    rng = np.random.default_rng(seed)
    variants = []
    for v in range(num_variants):
        spec = push_spec(cone)
        if v > 0:
            # Draw order is part of the scene: the same seed gives the same variants as before.
            spec.geom("link2").density = 1000.0 * rng.uniform(0.7, 1.3)
            spec.geom("box").mass = 0.3 * rng.uniform(0.7, 1.3)
            spec.geom("box").friction = [0.8 * rng.uniform(0.7, 1.3), 0.02, 0.001]
        variants.append(spec.compile())
    m = variants[0]
    if m.opt.timestep != PUSH_TIMESTEP:
        raise RuntimeError(f"{PUSH_ASSET} has timestep {m.opt.timestep}, the benchmark expects "
                           f"{PUSH_TIMESTEP}: restore the asset")
    return Scene(f"push[{cone}]", variants, State(m.key_qpos[0].copy(), np.zeros(m.nv)),
                 PUSH_HORIZON, PUSH_SUBSTEPS, _relative(PUSH_ASSET))


def file_scene(path: str | Path, horizon: int = PUSH_HORIZON,
               substeps: int = PUSH_SUBSTEPS) -> Scene:
    """An MJCF file as one variant, from its first keyframe (else qpos0) at rest.

    Raises:
        ValueError: the file is missing or does not compile (the message says which).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:
        raise ValueError(f"model file {str(path)!r} does not compile: {err}") from err
    qpos = model.key_qpos[0].copy() if model.nkey else model.qpos0.copy()
    return Scene(path.stem, [model], State(qpos, np.zeros(model.nv)), horizon, substeps,
                 str(path))


def _relative(path: Path) -> str:
    """``path`` inside the package, e.g. ``mppi_gym/assets/bench/capsule_arm_push.xml``."""
    root = Path(__file__).resolve().parents[2]
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)
