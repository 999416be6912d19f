"""A task is data plus a cost; a :class:`TaskEnv` is that task as a Gymnasium MuJoCo world.

The same MJCF is the world (stepped by MuJoCo C here) and the planner's dynamics (K randomized
copies in an engine). The observation is what a real robot would measure::

    obs = [qpos (nq), qvel (nv), goal (goal_dim), scene (scene_dim)]

``scene`` carries task parameters that are not MuJoCo state (an obstacle layout drawn per
episode); the planner writes them into its model copies through :meth:`Task.scene_edits`.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import warnings
from collections.abc import Mapping
from importlib import resources
from typing import Any, ClassVar

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from mppi_gym.agents.mppi import MPPIConfig
from mppi_gym.engines.base import FieldEdits, SensorLayout, Trajectory, apply_edits
from mppi_gym.randomization import Randomization, randomize_spec


def asset_path(*parts: str) -> str:
    """Absolute path of a file under ``mppi_gym/assets``."""
    return str(resources.files("mppi_gym").joinpath("assets", *parts))


@dataclasses.dataclass(frozen=True)
class ObsParts:
    """An observation split into its parts: qpos (nq,), qvel (nv,), goal, scene."""

    qpos: np.ndarray
    qvel: np.ndarray
    goal: np.ndarray
    scene: np.ndarray


def contact_normal_force(traj: Trajectory, sensors: list[str]) -> jax.Array:
    """(K, T) sum of the contact normal forces [N] read by MuJoCo ``contact`` sensors.

    Each sensor must be declared with ``data="found force"`` (it reads [found, normal,
    tangent1, tangent2] of its strongest contact, in the contact frame). Only the normal force
    counts: a tangential component along a direction the robot cannot move is left to the
    solver's regularisation and differs between engines. This is the paper's collision cost
    C_coll = w_c sum F_obst, for obstacles of any shape.
    """
    return jnp.abs(jnp.stack([traj.sensor(name)[..., 1] for name in sensors], axis=-1)).sum(-1)


class Task(abc.ABC):
    """The planner's side of a task: model, cost, randomization ranges and MPPI defaults.

    Subclasses set the class attributes and implement :meth:`cost_terms`. Weights are a frozen
    dataclass (``Weights``) whose defaults are the paper's; pass another to the constructor.

    Attributes:
        model_file: MJCF path relative to ``mppi_gym/assets`` (or override :meth:`spec`).
        substeps: physics steps per control step.
        goal_dim, scene_dim: sizes of the goal and scene parts of the observation.
        mppi: default MPPI settings for this task.
        randomization: ranges the planner's (and optionally the world's) variants come from.
        planner_options: MjOption fields set in the planner's model copies only (e.g. fewer
            solver iterations for speed); the world keeps the model's own.
        planner_compiler: MjSpec compiler fields for the planner's copies only, e.g.
            ``{"fusestatic": True}``: joint-less bodies merged into their parents, the same
            dynamics with fewer kinematic-tree levels (each level is a GPU kernel launch).
        engine_options: per engine name, keyword arguments for that engine's constructor
            (e.g. the warp engine's solver settings); what the agent's caller passes wins.
    """

    model_file: ClassVar[str]
    substeps: ClassVar[int] = 1
    goal_dim: ClassVar[int]
    scene_dim: ClassVar[int] = 0
    Weights: ClassVar[type]
    default_mppi: ClassVar[MPPIConfig] = MPPIConfig()
    default_randomization: ClassVar[Randomization] = Randomization()
    planner_options: ClassVar[Mapping[str, Any]] = {}
    planner_compiler: ClassVar[Mapping[str, Any]] = {}
    engine_options: ClassVar[Mapping[str, Mapping[str, Any]]] = {}

    def __init__(
        self,
        weights: Any = None,
        mppi: MPPIConfig | None = None,
        randomization: Randomization | None = None,
    ) -> None:
        self.weights = weights if weights is not None else self.Weights()
        if not isinstance(self.weights, self.Weights):
            raise TypeError(f"weights must be {self.Weights.__qualname__}, got "
                            f"{type(self.weights).__name__}")
        self.mppi = mppi if mppi is not None else self.default_mppi
        self.randomization = (randomization if randomization is not None
                              else self.default_randomization)
        try:
            model = self.spec().compile()
        except ValueError as err:
            raise ValueError(f"the model of task {type(self).__name__} does not compile: "
                             f"{err}") from err
        self.nq, self.nv, self.nu = model.nq, model.nv, model.nu
        self.layout = SensorLayout.from_model(model)
        self.control_dt = float(model.opt.timestep) * self.substeps

    # ------------------------------------------------------------------ model

    def planner_randomization(self, varies_meshes: bool = True) -> Randomization:
        """The ranges the planner's variants are drawn from, for an engine that can
        (``varies_meshes``) or cannot vary mesh geometry between rollouts
        (:attr:`Engine.varies_meshes`; MuJoCo Warp shares meshes between worlds).

        The task's :attr:`randomization`; without ``varies_meshes`` mesh geoms keep their
        nominal size (a warning says which) while masses, friction and primitive sizes vary.
        """
        rnd = self.randomization
        if varies_meshes or not rnd.geom_size:
            return rnd
        spec = self.planner_spec()
        meshes = [g for g in rnd.geom_size if spec.geom(g).type == mujoco.mjtGeom.mjGEOM_MESH]
        if not meshes:
            return rnd
        warnings.warn(
            f"{type(self).__name__}: this engine shares mesh geometry between rollouts, so the "
            f"planner's variants keep the nominal size of mesh geoms {meshes}; their masses "
            "and friction still vary", UserWarning, stacklevel=3)
        sizes = {g: v for g, v in rnd.geom_size.items() if g not in meshes}
        return dataclasses.replace(rnd, geom_size=sizes)

    def planner_spec(self) -> mujoco.MjSpec:
        """:meth:`spec` with :attr:`planner_compiler` applied: the planner copies' source."""
        spec = self.spec()
        for key, value in self.planner_compiler.items():
            if not hasattr(spec.compiler, key):
                raise ValueError(f"{type(self).__name__}.planner_compiler: MjSpec has no "
                                 f"compiler field {key!r}")
            setattr(spec.compiler, key, value)
        return spec

    def spec(self) -> mujoco.MjSpec:
        """A fresh MjSpec of the task's model (nominal parameters)."""
        path = asset_path(self.model_file)
        if not os.path.exists(path):
            raise FileNotFoundError(f"task model {path} does not exist")
        try:
            return mujoco.MjSpec.from_file(path)
        except ValueError as err:
            raise ValueError(f"task model {path} is not valid MJCF: {err}") from err

    def scene_edits(self, model: mujoco.MjModel, scene: np.ndarray) -> FieldEdits:
        """Model-field edits that put ``scene`` (scene_dim,) into a model copy."""
        return {}

    # ------------------------------------------------------------------ observation

    @property
    def obs_dim(self) -> int:
        return self.nq + self.nv + self.goal_dim + self.scene_dim

    def make_obs(self, qpos: np.ndarray, qvel: np.ndarray, goal: np.ndarray,
                 scene: np.ndarray) -> np.ndarray:
        return np.concatenate([qpos, qvel, goal, scene]).astype(np.float64)

    def split_obs(self, obs: np.ndarray) -> ObsParts:
        """Inverse of :meth:`make_obs` for one observation (obs_dim,)."""
        obs = np.asarray(obs)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"observation has shape {obs.shape}, expected ({self.obs_dim},)")
        a = self.nq
        b = a + self.nv
        c = b + self.goal_dim
        return ObsParts(obs[:a], obs[a:b], obs[b:c], obs[c:])

    # ------------------------------------------------------------------ cost

    @abc.abstractmethod
    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        """Each cost term (K, T) of the trajectories (K, T, ...) under ``controls`` (K, T, nu)."""

    def total_cost(self, traj: Trajectory, controls: jax.Array, goal: jax.Array) -> jax.Array:
        """(K, T) sum of :meth:`cost_terms`."""
        terms = list(self.cost_terms(traj, controls, goal).values())
        total = terms[0]
        for term in terms[1:]:
            total = total + term
        return total


class TaskEnv(MujocoEnv):
    """A Gymnasium MuJoCo environment around a :class:`Task`.

    ``reward = -cost`` of the step just taken (the planner's own cost, on the world's state);
    ``info`` holds each cost term, ``is_success`` and the task's metrics. ``terminated`` is set
    on success. Subclasses implement :meth:`sample_episode` and :meth:`episode_metrics`.

    Args:
        randomize_world: draw the world's own parameters from the task's randomization ranges
            at every reset (the world then differs from every planner variant).
        render_mode, width, height: as in Gymnasium's MuJoCo envs.
        task_kwargs: passed to the task (``weights``, ``mppi``, ``randomization``).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array", "depth_array"]}  # noqa: RUF012
    task_class: ClassVar[type[Task]]
    default_camera_config: ClassVar[dict[str, Any]] = {}

    def __init__(
        self,
        randomize_world: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **task_kwargs: Any,
    ) -> None:
        self.task = self.task_class(**task_kwargs)
        self.randomize_world = randomize_world
        self.metadata = {**type(self).metadata,
                         "render_fps": round(1.0 / self.task.control_dt)}
        self._goal = np.zeros(self.task.goal_dim)
        self._scene = np.zeros(self.task.scene_dim)
        self._cost_terms = jax.jit(self.task.cost_terms)
        obs_space = spaces.Box(-np.inf, np.inf, shape=(self.task.obs_dim,), dtype=np.float64)
        # MujocoEnv insists on an existing model path, but _initialize_simulation below builds
        # the model from the task's spec (which need not come from one file).
        MujocoEnv.__init__(
            self,
            asset_path(),
            frame_skip=self.task.substeps,
            observation_space=obs_space,
            render_mode=render_mode,
            width=width,
            height=height,
            default_camera_config=dict(self.default_camera_config),
        )

    # ------------------------------------------------------------------ simulation

    def _compile(self, rng: np.random.Generator | None) -> mujoco.MjModel:
        spec = self.task.spec()
        if rng is not None:
            randomize_spec(spec, self.task.randomization, rng)
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = self._compile(None)
        return model, mujoco.MjData(model)

    def _swap_model(self, model: mujoco.MjModel) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        renderer = self.mujoco_renderer
        renderer.close()
        renderer.model, renderer.data = self.model, self.data
        renderer._viewers, renderer.viewer = {}, None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gym.Env.reset(self, seed=seed)
        if self.randomize_world and not self.task.randomization.empty:
            self._swap_model(self._compile(self.np_random))
        mujoco.mj_resetData(self.model, self.data)
        obs = self.reset_model()
        if self.render_mode == "human":
            self.render()
        return obs, self._get_reset_info()

    def reset_model(self) -> np.ndarray:
        qpos, qvel, self._goal, self._scene = self.sample_episode(self.np_random)
        apply_edits(self.model, self.task.scene_edits(self.model, self._scene))
        self.set_state(qpos, qvel)
        self._episode_start()
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        return self.task.make_obs(self.data.qpos, self.data.qvel, self._goal, self._scene)

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.task.nu,):
            raise ValueError(f"action has shape {action.shape}, expected ({self.task.nu},)")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action holds NaN or inf: {action}")
        self.do_simulation(action, self.frame_skip)
        traj = Trajectory(
            qpos=self.data.qpos[None, None].copy(), qvel=self.data.qvel[None, None].copy(),
            sensordata=self.data.sensordata[None, None].copy(), layout=self.task.layout,
        )
        terms = {name: float(np.asarray(v)[0, 0]) for name, v in
                 self._cost_terms(traj, jnp.asarray(action[None, None]),
                                  jnp.asarray(self._goal)).items()}
        cost = float(sum(terms.values()))
        info: dict[str, Any] = {f"cost_{name}": value for name, value in terms.items()}
        info.update(self.episode_metrics(action))
        info.setdefault("is_success", False)
        if self.render_mode == "human":
            self.render()
        # Episodes end when the goal is reached, even when success is denied (e.g. a contact).
        terminated = bool(info.get("goal_reached", info["is_success"]))
        return self._get_obs(), -cost, terminated, False, info

    # ------------------------------------------------------------------ per task

    @abc.abstractmethod
    def sample_episode(
        self, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Start qpos (nq,), qvel (nv,), goal (goal_dim,) and scene (scene_dim,) from ``rng``."""

    def _episode_start(self) -> None:
        """Reset per-episode metric accumulators."""

    @abc.abstractmethod
    def episode_metrics(self, action: np.ndarray) -> dict[str, Any]:
        """``is_success`` and the task's metrics after the step just taken."""
