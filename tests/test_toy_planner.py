"""Adding a planner is one file: a toy one, written outside the package, runs through
``mppi-gym eval`` by its ``MODULE:CLASS``; the report names it and its plan is its rule's."""

import json

import numpy as np

from mppi_gym.cli import main

TOY = '''
import jax.numpy as jnp
from mppi_gym.planners import PlanUpdate, SamplingPlanner
from mppi_gym.settings import settings

@settings
class BestFewSettings:
    count: int = 2  # how many of the lowest-cost samples are averaged

class BestFew(SamplingPlanner):
    """The plan is the plain mean of the ``count`` lowest-cost samples."""
    name = "best-few"
    Settings = BestFewSettings
    built = []  # every instance, for the test to read the last plan of
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.built.append(self)
    def init_state(self, dtype):
        return ()
    def update(self, costs, controls, state):
        n = self.planner_settings.count
        chosen = jnp.zeros(costs.shape[0], bool).at[jnp.argsort(costs)[:n]].set(True)
        weights = jnp.where(chosen & jnp.isfinite(costs), 1.0 / n, 0.0)
        return PlanUpdate(jnp.einsum("k,ktu->tu", weights, controls), state, weights)
'''


def test_a_planner_defined_outside_the_package_runs_through_eval(tmp_path, monkeypatch):
    (tmp_path / "best_few.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "eval"
    assert main(["eval", "mppi_gym/PointNav-v0", "--agent", "best_few:BestFew", "--episodes",
                 "2", "--engine", "mujoco", "--samples", "64", "--planner-setting",
                 "BestFew.count=3", "--env-kwarg", "max_episode_steps=30", "--out", str(out),
                 "--json"]) == 0
    report = json.loads((out / "episodes.json").read_text())
    (agent,) = report["agents"]
    assert (agent["kind"], agent["label"]) == ("planner", "BestFew")
    assert agent["settings"]["planner"]["name"] == "best_few:BestFew"
    assert agent["settings"]["planner"]["settings"] == {"count": 3}
    assert report["complete"] and [e["seed"] for e in report["episodes"]] == [0, 1]
    assert all(e["steps"] > 1 and np.isfinite(e["return"]) for e in report["episodes"])
    import best_few  # the module eval imported: its planner's last plan follows the rule
    (planner,) = best_few.BestFew.built
    last = planner.last
    costs, controls = np.asarray(last.costs), np.asarray(last.controls)
    best = np.argsort(costs)[:3]
    np.testing.assert_allclose(np.asarray(last.weights)[best], 1 / 3)
    expected = np.clip(controls[best].mean(0), planner.low, planner.high)
    np.testing.assert_allclose(last.plan, expected, rtol=1e-5, atol=1e-6)
