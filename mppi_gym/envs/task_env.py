"""One Gymnasium MuJoCo world for any :class:`~mppi_gym.tasks.Task`.

The world is stepped by MuJoCo C from the task's own model: the planner's copies are the same
MJCF, so MPPI and the world share one physics. Per episode the task draws the start state, goal
and scene (:meth:`Task.sample_episode`) and keeps the record of success and metrics
(:meth:`Task.episode_metrics`); this class only runs the loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from mppi_gym.engines.base import Trajectory
from mppi_gym.engines.model_edits import apply_edits
from mppi_gym.engines.mujoco import counted_warnings
from mppi_gym.envs.registry import build_task
from mppi_gym.randomization import randomize_spec
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task, asset_path

__all__ = ["TaskEnv"]

# The warnings MuJoCo raises (and resets the simulation after) when its state blows up.
_INSTABILITY = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                mujoco.mjtWarning.mjWARN_BADQACC)


class TaskEnv(MujocoEnv):
    """A task as a Gymnasium world.

    ``observation = [qpos, qvel, goal, scene]`` (a float64 Box), ``reward = -cost`` of the step
    just taken (the planner's own cost, on the world's state; ``reward="shaped"`` selects the
    task's reward for RL instead), ``terminated`` when the task's
    metrics say the goal is reached (``info["goal_reached"]``, else ``info["is_success"]``),
    ``info`` holds each cost term as ``cost_<name>``, ``is_success`` and the task's metrics.
    Time limits come from the registration (``max_episode_steps``). ``info["unstable"]`` is
    True when MuJoCo found the world's own simulation unstable during the step (NaN, infinite
    or huge qpos, qvel or qacc) and reset it; the episode is then truncated.

    Args:
        task: a Task instance, a Task class or ``"module:ClassName"``; a class is built with
            ``task_kwargs``.
        randomize_world: draw the world's own parameters from the task's randomization ranges
            at every reset (the world then differs from every planner variant); None: the
            task's default (``Task.randomize_world``).
        render_mode, width, height: as in Gymnasium's MuJoCo envs.
        reward: ``"cost"`` (default): ``reward = -cost``, the planner's objective; ``"shaped"``
            (tasks that define one, :attr:`Task.rewards`): the task's shaped reward for RL
            (:meth:`Task.shaped_reward`, :mod:`mppi_gym.tasks.rewards`), its terms in ``info``
            as ``reward_<name>``; ``is_success`` and the metrics are the same under both.
        reward_weights: the shaped reward's weights (the task's
            ``default_reward_weights`` type); None: the task's defaults.
        **task_kwargs: the task's options (e.g. ``goal_pose=2``, ``weights=...``).

    Register a task of your own with ``gymnasium.register("my/Task-v0",
    entry_point="mppi_gym.envs:TaskEnv", kwargs={"task": MyTask}, max_episode_steps=200)``.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array", "depth_array"]}  # noqa: RUF012

    def __init__(
        self,
        task: Task | type[Task] | str,
        *,
        randomize_world: bool | None = None,
        reward: str = "cost",
        reward_weights: Any = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **task_kwargs: Any,
    ) -> None:
        if isinstance(task, Task):
            if task_kwargs:
                raise TypeError(f"task options {sorted(task_kwargs)} given with a built task "
                                f"{type(task).__name__}; pass the class to build it with them")
            self.task = task
        else:
            self.task = build_task(task, task_kwargs, context="; the world's: "
                                   "randomize_world, render_mode, width, height, reward, "
                                   "reward_weights")
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive int (pixels), got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        if randomize_world is not None and not isinstance(randomize_world, bool):
            raise TypeError(f"randomize_world must be True, False or None, got "
                            f"{randomize_world!r}")
        self.randomize_world = (self.task.randomize_world if randomize_world is None
                                else randomize_world)
        if not isinstance(reward, str):
            raise TypeError(f"reward must be one of {self.task.rewards}, got {reward!r}")
        self.reward = reward
        self.reward_weights = self.task.reward_weights(reward, reward_weights)
        self._shaping: Any = None  # the episode's shaped reward (reward="shaped")
        self.metadata = {**type(self).metadata,
                         "render_fps": round(1.0 / self.task.control_dt)}
        self._episode: Any = None
        self._metrics: EpisodeMetrics | None = None
        self._steps = 0
        # The world evaluates one state at a time: K = T = 1, on the host whatever JAX's
        # default device: on a GPU one state's cost is launches and a round trip per step,
        # queued behind the planner's work.
        self.task.check_cost_terms(1, 1)
        self._cost_terms = jax.jit(self.task.cost_terms)
        try:
            self._host: jax.Device | None = jax.devices("cpu")[0]
        except RuntimeError:  # JAX_PLATFORMS without cpu: JAX's default device, as asked
            self._host = None
        # Puts back the fields the running episode's scene edits wrote into self.model.
        self._undo_scene: tuple[mujoco.MjModel, Callable[[], None]] | None = None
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
            default_camera_config=dict(self.task.camera),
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
        # sample_episode gets the world's model as compiled (randomized), not as the last
        # episode's scene left it: a layout check must not see the old obstacles.
        if self._undo_scene is not None and self._undo_scene[0] is self.model:
            self._undo_scene[1]()
        self._undo_scene = None
        episode = self._check_episode(self.task.sample_episode(self.model, self.np_random))
        undo = apply_edits(self.model, self.task.scene_edits(self.model, episode.scene))
        self._undo_scene = (self.model, undo)
        self.task.show_goal(self.model, self.data, episode.goal)
        self.set_state(episode.qpos, episode.qvel)
        self._episode = episode
        self._steps = 0
        self._metrics = self.task.episode_metrics(self.model, self.data, episode)
        self._start_shaping()
        return self._get_obs()

    def _check_episode(self, episode: Any) -> Episode:
        """``episode`` as the world can use it, else a ValueError naming the task, the field
        and the shape got and expected (a goal of the wrong length would otherwise give
        observations of the wrong size, a wrong qpos a bare AssertionError)."""
        task = self.task
        name = type(task).__name__
        if not isinstance(episode, Episode):
            raise TypeError(f"{name}.sample_episode must return an Episode, got "
                            f"{type(episode).__name__}")
        for field, size in (("qpos", task.nq), ("qvel", task.nv), ("goal", task.goal_dim),
                            ("scene", task.scene_dim)):
            value = getattr(episode, field)
            try:
                array = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError, OverflowError):
                raise TypeError(f"{name}.sample_episode returned an Episode whose {field} is "
                                f"not numbers: {value!r}") from None
            if array.shape != (size,):
                raise ValueError(f"{name}.sample_episode returned an Episode with {field} of "
                                 f"shape {array.shape}, expected ({size},)")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name}.sample_episode returned an Episode whose {field} "
                                 f"holds NaN or inf: {array}")
        return episode

    def _start_shaping(self) -> None:
        """A fresh shaped reward for the current episode and state (reward="shaped")."""
        if self.reward == "shaped":
            self._shaping = self.task.shaped_reward(self.model, self.data, self._episode,
                                                    self.reward_weights)

    def set_goal(self, goal: Any) -> np.ndarray:
        """Move the running episode's goal to ``goal`` (goal_dim,), e.g. from a viewer.

        The next observations carry it (so the planner sees it), the world's goal marker moves
        there (:meth:`Task.show_goal`) and the episode's metrics start a new record against it
        from the current state (success, path length and contacts count from the change).
        Returns the observation (obs_dim,) with the new goal.
        """
        if self._episode is None:
            raise gym.error.ResetNeeded("call reset() before set_goal()")
        try:
            value = np.array(goal, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise TypeError(f"goal must be {self.task.goal_dim} numbers, got {goal!r}: {err}"
                            ) from None
        if value.shape != (self.task.goal_dim,):
            raise ValueError(f"goal has shape {value.shape}, expected ({self.task.goal_dim},) "
                             f"for task {type(self.task).__name__}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"goal holds NaN or inf: {value}")
        episode = dataclasses.replace(self._episode, goal=value)
        metrics = self.task.episode_metrics(self.model, self.data, episode)  # may refuse it
        self.task.show_goal(self.model, self.data, value)
        self._episode, self._metrics = episode, metrics
        self._start_shaping()  # progress is measured toward the new goal from here
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        episode = self._episode
        goal = episode.goal if episode is not None else np.zeros(self.task.goal_dim)
        scene = episode.scene if episode is not None else np.zeros(self.task.scene_dim)
        return self.task.make_obs(self.data.qpos, self.data.qvel, goal, scene)

    def step(self, action: Any):
        if self._metrics is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        try:
            action = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise TypeError(f"action must be an array of {self.task.nu} numbers, got "
                            f"{type(action).__name__}: {err}") from None
        if action.shape != (self.task.nu,):
            raise ValueError(f"action has shape {action.shape}, expected ({self.task.nu},)")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action holds NaN or inf: {action}")
        warned = self._instability_warnings()
        # MuJoCo's own warnings are taken (not printed, no MUJOCO_LOG.TXT in the user's
        # folder): info["unstable"] reports the ones that matter, "mujoco_warnings" counts all.
        with counted_warnings() as seen:
            self.do_simulation(action, self.frame_skip)
            # A physics step computes sensors, contacts and positions before it integrates:
            # bring them to the state the action produced, which the step's cost and metrics
            # read (as the planner's rollouts do). It leaves the state and next step unchanged.
            mujoco.mj_forward(self.model, self.data)
        unstable = self._instability_warnings() > warned
        self._steps += 1
        traj = Trajectory(
            qpos=self.data.qpos[None, None].copy(), qvel=self.data.qvel[None, None].copy(),
            sensordata=self.data.sensordata[None, None].copy(), layout=self.task.layout,
        )
        with jax.default_device(self._host):
            terms = {name: float(np.asarray(v)[0, 0]) for name, v in
                     self._cost_terms(traj, jnp.asarray(action[None, None]),
                                      jnp.asarray(self._episode.goal)).items()}
        cost = float(sum(terms.values()))
        info: dict[str, Any] = {f"cost_{name}": value for name, value in terms.items()}
        info["unstable"] = unstable
        if seen:
            info["mujoco_warnings"] = len(seen)
        info.update(self._metrics.step(self.model, self.data, self._steps * self.dt))
        if "is_success" not in info:
            raise KeyError(f"{type(self._metrics).__name__}.step returned no 'is_success'")
        if self.render_mode == "human":
            self.render()
        # Episodes end when the goal is reached, even when success is denied (e.g. a contact).
        terminated = bool(info.get("goal_reached", info["is_success"]))
        reward = -cost
        if self._shaping is not None:
            shaped = self._shaping.step(self.model, self.data, action, info)
            info.update({f"reward_{name}": value for name, value in shaped.items()})
            reward = float(sum(shaped.values()))
        return self._get_obs(), reward, terminated, unstable, info

    def _instability_warnings(self) -> int:
        """How often MuJoCo has reset this world's simulation for a blown-up state."""
        return sum(int(self.data.warning[int(kind)].number) for kind in _INSTABILITY)
