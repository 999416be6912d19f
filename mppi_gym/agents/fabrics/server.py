"""The optimization-fabrics planner as a process: JSON lines on stdin, JSON lines on stdout.

This file runs in the fabrics environment (``bash scripts/fabrics_env.sh`` makes
``.venv-fabrics``), never in the package's own: PyPI ``fabrics`` 0.10.0 pins ``numpy<2`` and, as
a run-time dependency, ``pytest==6.2.5``, while the package's stack (jax 0.10, numpy 2.4,
pytest 8+) needs numpy 2. It imports nothing of ``mppi_gym``, only fabrics, its dependencies and
the standard library, and it is the one module that touches fabrics at all (behind the version
check below). :class:`mppi_gym.agents.fabrics.FabricsAgent` starts it with
``<fabrics python> server.py`` and talks to it through
:class:`mppi_gym.agents.fabrics.client.PlannerProcess`.

Requests, one JSON object a line; every answer has ``"ok"`` (and ``"error"`` when false):

- ``{"op": "build", "dof", "urdf" (text), "root_link", "end_links", "planner" (keyword arguments
  of ``ParameterizedFabricPlanner``: the fabrics' expressions as strings), "construction":
  "components" | "problem", "components" (``set_components`` arguments; ``goal`` a goal
  composition dict) or "problem" (``load_problem_configuration``'s dict), "fixed_args"
  (parameters passed with every action, e.g. body radii), "goal_weight"}`` -> ``{"version",
  "build_s", "inputs"}``. Builds the symbolic planner once (fabrics 0.10: ``concretize`` in
  acceleration mode); obstacles are parameters, so one build serves every episode.
- ``{"op": "act", "q", "qdot", "goal", "obstacles" ((N, 4) x, y, z, radius)}`` ->
  ``{"qddot", "solve_s"}``: the fabric's joint acceleration and the time ``compute_action``
  took in this process [s].
  With ``"kinematics_only": true`` only the forward kinematics is built (for ``fk``).
- ``{"op": "fk", "q" ((B, dof) or (dof,)), "links"}`` -> ``{"positions"}``: (B, len(links), 3)
  link origins in the root frame from the same forward kinematics the planner uses.

The first line the server writes is its hello: ``{"ok", "version", "versions" (fabrics, casadi,
forwardkinematics, mpscenes, numpy), "python"}``, or ``ok`` false with the reason (another
fabrics version than the one this file is written for).

Library output (fabrics prints to stdout) is moved to stderr, so stdout carries only answers.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from importlib import metadata
from typing import Any

TESTED_VERSION = "0.10.0"


# The distributions whose versions decide the planner's numbers (reported by the hello line).
PACKAGES = ("fabrics", "casadi", "forwardkinematics", "mpscenes", "numpy")


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "none"


def _fabrics_version() -> str:
    return _version("fabrics")


class Server:
    """One planner per process; ``handle(request) -> answer``."""

    def __init__(self) -> None:
        self.planner: Any = None
        self.fk: Any = None
        self.fixed: dict[str, Any] = {}
        self.goal_weight = 1.0
        self.num_obstacles = 0
        self.dof = 0

    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        op = request.get("op")
        if op == "build":
            return self.build(request)
        if op == "act":
            return self.act(request)
        if op == "fk":
            return self.forward(request)
        raise ValueError(f"unknown op {op!r}; expected build, act or fk")

    def build(self, request: dict[str, Any]) -> dict[str, Any]:
        import numpy as np
        from fabrics.planner.parameterized_planner import ParameterizedFabricPlanner
        from forwardkinematics.urdfFks.generic_urdf_fk import GenericURDFFk
        from mpscenes.goals.goal_composition import GoalComposition

        start = time.perf_counter()
        self.dof = int(request["dof"])
        self.fk = GenericURDFFk(request["urdf"], root_link=request["root_link"],
                                end_links=list(request["end_links"]))
        if self.fk.n() != self.dof:
            raise ValueError(f"the URDF chain has {self.fk.n()} joints, the task {self.dof}")
        if request.get("kinematics_only"):
            return {"ok": True, "version": _fabrics_version(),
                    "build_s": time.perf_counter() - start}
        planner = ParameterizedFabricPlanner(self.dof, self.fk, **request["planner"])
        if request["construction"] == "components":
            kwargs = dict(request["components"])
            kwargs["goal"] = GoalComposition(name="goal", content_dict=kwargs["goal"])
            self.num_obstacles = int(kwargs.get("number_obstacles", 1))
            planner.set_components(**kwargs)
        elif request["construction"] == "problem":
            problem = request["problem"]
            self.num_obstacles = int(problem["environment"]["number_spheres"]["static"])
            planner.load_problem_configuration(problem)
        else:
            raise ValueError(f"construction must be 'components' or 'problem', got "
                             f"{request['construction']!r}")
        planner.concretize(mode="acc")
        self.planner = planner
        self.fixed = {k: np.asarray(v, dtype=float) for k, v in request["fixed_args"].items()}
        self.goal_weight = float(request["goal_weight"])
        return {"ok": True, "version": _fabrics_version(), "build_s": time.perf_counter() - start}

    def act(self, request: dict[str, Any]) -> dict[str, Any]:
        import numpy as np

        if self.planner is None:
            raise RuntimeError("no planner: send a build request first")
        obstacles = np.asarray(request["obstacles"], dtype=float).reshape(-1, 4)
        if len(obstacles) != self.num_obstacles:
            raise ValueError(f"{len(obstacles)} obstacles, the planner was built for "
                             f"{self.num_obstacles}")
        args: dict[str, Any] = {
            "q": np.asarray(request["q"], dtype=float),
            "qdot": np.asarray(request["qdot"], dtype=float),
            "x_goal_0": np.asarray(request["goal"], dtype=float),
            "weight_goal_0": np.array([self.goal_weight]),
            **self.fixed,
        }
        for i, (x, y, z, r) in enumerate(obstacles):
            args[f"x_obst_{i}"] = np.array([x, y, z])
            args[f"radius_obst_{i}"] = np.array([r])
        start = time.perf_counter()
        qddot = self.planner.compute_action(**args)
        solve_s = time.perf_counter() - start
        return {"ok": True, "qddot": [float(v) for v in np.ravel(qddot)], "solve_s": solve_s}

    def forward(self, request: dict[str, Any]) -> dict[str, Any]:
        import numpy as np

        if self.fk is None:
            raise RuntimeError("no kinematics: send a build request first")
        qs = np.asarray(request["q"], dtype=float).reshape(-1, self.dof)
        positions = [[np.asarray(self.fk.numpy(q, link, position_only=True), dtype=float)
                      .ravel()[:3].tolist() for link in request["links"]] for q in qs]
        return {"ok": True, "positions": positions}


def main() -> int:
    # Answers go to the real stdout; anything a library prints goes to stderr instead.
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    version = _fabrics_version()
    if version != TESTED_VERSION:
        answers.write(json.dumps({"ok": False, "error": (
            f"fabrics {version} found; this server is written for fabrics {TESTED_VERSION} "
            "(its planner API and default expressions): run bash scripts/fabrics_env.sh")}) + "\n")
        return 3
    versions = {name: _version(name) for name in PACKAGES}
    answers.write(json.dumps({"ok": True, "version": version, "versions": versions,
                              "python": sys.version.split()[0]}) + "\n")
    server = Server()
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            answer = server.handle(json.loads(line))
        except Exception as err:  # every failure is answered, the process keeps serving
            traceback.print_exc(file=sys.stderr)
            answer = {"ok": False, "error": f"{type(err).__name__}: {err}"}
        answers.write(json.dumps(answer) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
