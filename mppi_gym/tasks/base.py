"""A task is data plus a cost: everything the planner and the world need to know of it.

The same MuJoCo model is the world (a Gymnasium env stepped by MuJoCo C, see
:class:`mppi_gym.envs.TaskEnv`) and the planner's dynamics (K randomized copies in an engine).
A :class:`Task` holds, for one problem: the model (:meth:`Task.spec`, whose MJCF declares the
sensors the cost reads), the cost terms, the randomization ranges, the planner's defaults (MPPI
and engine settings), and what the world needs: an episode sampler (start state, goal, scene)
and the success metrics. Nothing here imports Gymnasium.

The observation is what a real robot would measure::

    obs = [qpos (nq), qvel (nv), goal (goal_dim), scene (scene_dim)]

``scene`` carries task parameters that are not MuJoCo state (an obstacle layout drawn per
episode); the planner writes them into its model copies through :meth:`Task.scene_edits`.
To try a layout (e.g. in :meth:`Task.sample_episode`: does an obstacle touch the robot?), write
the edits into a copy with :func:`~mppi_gym.engines.apply_edits` (``copy = model.__copy__()``;
``apply_edits(copy, self.scene_edits(copy, scene))``), or into the model itself and call the
``undo`` it returns.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import warnings
from collections.abc import Mapping
from importlib import resources
from typing import Any, ClassVar, NamedTuple

import jax
import mujoco
import numpy as np

from mppi_gym.engines.base import FieldEdits, SensorLayout, Trajectory
from mppi_gym.engines.model_edits import apply_options
from mppi_gym.randomization import Randomization, make_variants
from mppi_gym.settings import MPPIConfig, PlannerSettings
from mppi_gym.tasks.checks import check_cost_terms
from mppi_gym.tasks.episode import Episode, ObsParts
from mppi_gym.tasks.hooks import BaselineHooks

__all__ = ["Episode", "EpisodeMetrics", "ObsParts", "PlannerModels", "Task", "asset_path"]


def asset_path(*parts: str) -> str:
    """Absolute path of a file under ``mppi_gym/assets``."""
    return str(resources.files("mppi_gym").joinpath("assets", *parts))


class PlannerModels(NamedTuple):
    """The planner's model copies of a task (:meth:`Task.planner_models`)."""

    model: mujoco.MjModel  # the nominal planner model (no randomization): sizes, control ranges
    variants: list[mujoco.MjModel]  # (V,) randomized copies; rollout k uses variant k mod V
    randomization: Randomization  # the ranges the variants were drawn from


class EpisodeMetrics(abc.ABC):
    """The world's record of one episode: success and the task's metrics after every step.

    A task makes one at every reset (:meth:`Task.episode_metrics`); the world calls
    :meth:`step` after each control step and puts what it returns into ``info``.
    """

    @abc.abstractmethod
    def step(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> dict[str, Any]:
        """``info`` entries after the step just taken, ``time`` seconds into the episode.

        Must hold ``is_success`` (bool). ``goal_reached`` (bool), where given, ends the episode
        (``terminated``) even when success is denied, e.g. after a contact; without it the
        episode ends on success. Every other entry is a metric of the task.
        """


@dataclasses.dataclass(frozen=True)
class NoWeights:
    """The weights of a task that declares none (its costs carry their own scales)."""


class Task(BaselineHooks, abc.ABC):
    """One problem: model, cost, randomization, planner defaults, episodes and success.

    A subclass sets the class attributes and implements :meth:`cost_terms`; a world also needs
    :meth:`sample_episode` and :meth:`episode_metrics`. Weights are a frozen dataclass
    (``Weights``) whose defaults are the paper's; pass another to the constructor.

    Attributes:
        model_file: the MJCF file, absolute or relative to ``mppi_gym/assets``; or override
            :meth:`spec` to build the model in code (a URDF robot attached into a scene).
        substeps: physics steps per control step.
        goal_dim, scene_dim: sizes of the goal and scene parts of the observation.
        Weights: the frozen dataclass of cost weights.
        default_mppi: MPPI settings of this task.
        default_randomization: ranges the planner's (and optionally the world's) variants come
            from.
        default_planner: how the planner's model copies differ from the world (MjOption and
            compiler fields) and each engine's settings.
        randomize_world: whether the world draws its own parameters from the randomization
            ranges at every reset by default (``gym.make(id, randomize_world=...)`` overrides).
        camera: the world's default camera (Gymnasium's ``default_camera_config``).
        default_reward_weights: the weights of the task's shaped reward for RL
            (``gym.make(id, reward="shaped")``, :meth:`shaped_reward`); None where the task
            offers only ``reward="cost"``.
        feature_maps: the names of the task's RL feature maps (:meth:`rl_features`).

    The RL baselines and fabrics ask a task for what they need through optional hooks
    (:class:`~mppi_gym.tasks.hooks.BaselineHooks`), each refusing by name where the task does
    not implement it: :meth:`shaped_reward`, :meth:`rl_features`, :meth:`goal_test` (the goal
    in JAX, for Brax) and :meth:`fabrics_problem`.

    Args:
        weights, mppi, randomization, planner: instead of the defaults above.
    """

    model_file: ClassVar[str]
    substeps: ClassVar[int] = 1
    goal_dim: ClassVar[int]
    scene_dim: ClassVar[int] = 0
    Weights: ClassVar[type] = NoWeights
    default_mppi: ClassVar[MPPIConfig] = MPPIConfig()
    default_randomization: ClassVar[Randomization] = Randomization()
    default_planner: ClassVar[PlannerSettings] = PlannerSettings()
    randomize_world: ClassVar[bool] = False
    camera: ClassVar[Mapping[str, Any]] = {}

    def __init__(
        self,
        *,
        weights: Any = None,
        mppi: MPPIConfig | None = None,
        randomization: Randomization | None = None,
        planner: PlannerSettings | None = None,
    ) -> None:
        name = type(self).__name__
        self.weights = weights if weights is not None else self.Weights()
        if not isinstance(self.weights, self.Weights):
            raise TypeError(f"{name}: weights must be {self.Weights.__qualname__}, got "
                            f"{type(self.weights).__name__}")
        for label, value, cls in (("mppi", mppi, MPPIConfig),
                                  ("randomization", randomization, Randomization),
                                  ("planner", planner, PlannerSettings)):
            if value is not None and not isinstance(value, cls):
                raise TypeError(f"{name}: {label} must be a {cls.__name__}, got "
                                f"{type(value).__name__}: {value!r}")
        self.mppi = mppi if mppi is not None else self.default_mppi
        self.randomization = (randomization if randomization is not None
                              else self.default_randomization)
        self.planner = planner if planner is not None else self.default_planner
        substeps = self.substeps
        # Checked here, before anything divides by it (the world's frame_skip, control_dt).
        if (not isinstance(substeps, int | np.integer) or isinstance(substeps, bool | np.bool_)
                or substeps < 1):
            raise ValueError(f"{name}.substeps must be a positive int (physics steps per "
                             f"control step), got {substeps!r}")
        file = getattr(self, "model_file", None)
        source = (f" ({file if os.path.isabs(file) else asset_path(file)})"
                  if isinstance(file, str) and file and type(self).spec is Task.spec else "")
        try:
            model = self.spec().compile()
        except ValueError as err:
            raise ValueError(f"the model of task {name}{source} does not compile: {err}"
                             ) from err
        if model.nu == 0:
            raise ValueError(f"the model of task {name}{source} has no actuators (nu = 0): "
                             "there is nothing to plan; add an <actuator> for each control")
        self.nq, self.nv, self.nu = model.nq, model.nv, model.nu
        self.layout = SensorLayout.from_model(model)
        self.nsensordata = model.nsensordata
        self.control_dt = float(model.opt.timestep) * self.substeps
        limited = model.actuator_ctrllimited.astype(bool)
        # (nu,) each control's range; -inf / inf where the actuator is not limited
        self.ctrl_low = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
        self.ctrl_high = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)

    # ------------------------------------------------------------------ model

    def spec(self) -> mujoco.MjSpec:
        """A fresh MjSpec of the task's model (nominal parameters)."""
        file = getattr(self, "model_file", None)
        if not isinstance(file, str) or not file:
            raise TypeError(f"task {type(self).__name__} has no model_file (got {file!r}): set "
                            "model_file to an MJCF path, or override spec() to build the model")
        path = file if os.path.isabs(file) else asset_path(file)
        if not os.path.exists(path):
            raise FileNotFoundError(f"task model {path} does not exist (model_file is absolute "
                                    "or relative to mppi_gym/assets; or override spec())")
        try:
            return mujoco.MjSpec.from_file(path)
        except ValueError as err:
            raise ValueError(f"task model {path} is not valid MJCF: {err}") from err

    @property
    def planner_substeps(self) -> int:
        """Physics steps per control step in the planner's copies (``planner.substeps``, or
        the world's :attr:`substeps`)."""
        return self.planner.substeps or self.substeps

    def planner_spec(self) -> mujoco.MjSpec:
        """:meth:`spec` with the planner's compiler fields applied: its copies' source."""
        spec = self.spec()
        for key, value in self.planner.compiler.items():
            setattr(spec.compiler, key, value)
        return spec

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

    def planner_models(self, num_variants: int, seed: int, varies_meshes: bool = True
                       ) -> PlannerModels:
        """The planner's model copies: the nominal model and ``num_variants`` (V) randomized
        variants drawn with ``seed`` from :meth:`planner_randomization` (for an engine that can
        or cannot vary meshes, ``varies_meshes``), each compiled from :meth:`planner_spec` with
        the planner's MjOption fields (``planner.options``) and, where ``planner.substeps``
        differs from :attr:`substeps`, the time step ``control_dt / planner_substeps``.

        Returns:
            :class:`PlannerModels`: ``model`` (one ``mujoco.MjModel``), ``variants`` (a list
            of V ``mujoco.MjModel``, the engine's input) and ``randomization``.
        """
        randomization = self.planner_randomization(varies_meshes)
        spec = self.planner_spec()
        nominal = spec.copy().compile()
        variants = make_variants(spec, randomization, num_variants, seed)
        for copy in (nominal, *variants):
            apply_options(copy, self.planner.options)
            if self.planner_substeps != self.substeps:
                copy.opt.timestep = self.control_dt / self.planner_substeps
        return PlannerModels(nominal, variants, randomization)

    def scene_edits(self, model: mujoco.MjModel, scene: np.ndarray) -> FieldEdits:
        """Model-field edits that put ``scene`` (scene_dim,) into a model copy (world and
        planner alike); e.g. :func:`~mppi_gym.engines.primitive_geom_edits`. They are written
        by :func:`~mppi_gym.engines.apply_edits`, which a task can call itself to try a
        layout on a copy of ``model``."""
        return {}

    def brake_action(self) -> np.ndarray:
        """(nu,) the control that stops the robot when no plan comes in time: what the
        real-time loop and the bridge's clients apply (``mppi_gym.realtime``).

        Default: zero, clipped into the control range. For a velocity actuator (every robot of
        the package's tasks but MobilePickPlace's arm) that is zero velocity, a stop; for a
        motor it is zero force or torque, which lets a torque-controlled arm sag under
        gravity. A task whose actuators need another stop overrides this; it must be a
        constant (the bridge sends it to its clients once).
        """
        return np.clip(np.zeros(self.nu), self.ctrl_low, self.ctrl_high)

    # ------------------------------------------------------------------ observation

    @property
    def obs_dim(self) -> int:
        return self.nq + self.nv + self.goal_dim + self.scene_dim

    def make_obs(self, qpos: np.ndarray, qvel: np.ndarray, goal: np.ndarray,
                 scene: np.ndarray) -> np.ndarray:
        """(obs_dim,) observation from its parts."""
        return np.concatenate([qpos, qvel, goal, scene]).astype(np.float64)

    def split_obs(self, obs: np.ndarray) -> ObsParts:
        """Inverse of :meth:`make_obs` for one observation (obs_dim,)."""
        obs = np.asarray(obs)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"observation has shape {obs.shape}, expected ({self.obs_dim},) "
                             f"for task {type(self).__name__}")
        a = self.nq
        b = a + self.nv
        c = b + self.goal_dim
        return ObsParts(obs[:a], obs[a:b], obs[b:c], obs[c:])

    # ------------------------------------------------------------------ cost

    @abc.abstractmethod
    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        """Each cost term (K, T) of the trajectories (K, T, ...) under ``controls`` (K, T, nu),
        for ``goal`` (goal_dim,); pure ``jax.numpy``, read from ``traj.sensor(name)``."""

    def check_cost_terms(self, num_samples: int, horizon: int) -> None:
        """Refuse :meth:`cost_terms` that do not return a non-empty mapping of names to (K, T)
        real arrays for K = ``num_samples``, T = ``horizon``, or that are not pure
        ``jax.numpy``; the message names the term and the shape got and expected. Traced with
        abstract arrays, nothing runs: every agent and world calls it once when built (see
        :func:`mppi_gym.tasks.checks.check_cost_terms`)."""
        check_cost_terms(self, num_samples, horizon)

    def total_cost(self, traj: Trajectory, controls: jax.Array, goal: jax.Array) -> jax.Array:
        """(K, T) sum of :meth:`cost_terms`."""
        terms = list(self.cost_terms(traj, controls, goal).values())
        if not terms:
            raise ValueError(f"{type(self).__name__}.cost_terms returned no terms; it must "
                             "return a mapping of names to (K, T) arrays")
        total = terms[0]
        for term in terms[1:]:
            total = total + term
        return total

    # ------------------------------------------------------------------ the world's episodes

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        """The start state, goal and scene of one episode, drawn from ``rng`` alone.

        ``model`` is the world's (possibly randomized) model, e.g. for joint addresses or a
        reachability check. It holds no scene edits: the world puts back what the previous
        episode's :meth:`scene_edits` wrote before it calls this (and applies this episode's
        after). To check a layout, edit a copy (see :func:`~mppi_gym.engines.apply_edits`).
        The world checks the returned Episode: qpos (nq,), qvel (nv,), goal (goal_dim,) and
        scene (scene_dim,), all finite.
        """
        raise NotImplementedError(
            f"{type(self).__name__} defines no sample_episode(model, rng): a planner needs only "
            "the model and the cost, but a world (TaskEnv) needs its episodes")

    def show_goal(
        self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray
    ) -> None:
        """Put the world's goal marker (a site or mocap body) at ``goal``; default: none."""

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        """A fresh record of one episode, made when the world has reset to ``episode``."""
        raise NotImplementedError(
            f"{type(self).__name__} defines no episode_metrics(model, data, episode): a world "
            "(TaskEnv) needs success and metrics (see mppi_gym.tasks.ObstacleCourseMetrics)")
