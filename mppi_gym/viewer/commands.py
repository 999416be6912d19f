"""The command-line side of the viewer: ``mppi-gym view ID`` and ``run --realtime --viewer``.

:func:`add_view_command` registers ``view``; :func:`add_viewer_arguments` adds ``--viewer``
and ``--viewer-port`` to ``run``, :func:`check_viewer_arguments` refuses them without
``--realtime``, and :func:`realtime_viewer` hands ``run_realtime`` the hook that attaches the
viewer to its loop. The CLI builds the world and the agent (its argument checks).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["add_view_command", "add_viewer_arguments", "check_viewer_arguments",
           "realtime_viewer"]

DEFAULT_PORT = 8080


def port_number(text: str) -> int:
    """argparse type: a TCP port, 0..65535 (0: any free one)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535 (0: any free port), got {text}")
    return value


def add_view_command(sub: Any, world_and_agent: Callable[[argparse.Namespace],
                                                         tuple[Any, Any]]
                     ) -> argparse.ArgumentParser:
    """Register ``mppi-gym view``; ``world_and_agent(args)`` is the CLI's builder of ``run``
    (the same shared options, which the CLI adds to the returned parser, and checks)."""
    from mppi_gym.settings.arguments import non_negative_int

    view = sub.add_parser(
        "view", help="watch MPPI live in a web viewer (or MuJoCo's, --desktop)",
        description="Run MPPI on a task and show it live in the browser: the world in 3D, "
                    "the K rollouts of each plan as traces (weighted mean orange, best "
                    "magenta), plots of cost, eta and act time, and controls to pause, step, "
                    "move the goal and change the cost weights. Prints the page's URL; "
                    "Ctrl-C stops. Needs the viewer extra: pip install -e '.[viewer]'.",
        epilog="example: mppi-gym view mppi_gym/PointNav-v0 --samples 64 --port 8080")
    view.add_argument("id", help="task id, e.g. mppi_gym/PointNav-v0 (see `mppi-gym list`)")
    view.add_argument("--host", default="127.0.0.1",
                      help="where to serve the page (default 127.0.0.1; 0.0.0.0: every "
                           "interface)")
    view.add_argument("--port", type=port_number, default=DEFAULT_PORT,
                      help=f"the page's port (default {DEFAULT_PORT}; 0: any free one)")
    view.add_argument("--trace", default=None, metavar="SENSOR",
                      help="the framepos sensor the traces follow (default: the task's first)")
    view.add_argument("--paused", action="store_true", help="start paused")
    view.add_argument("--steps", type=non_negative_int, default=None, metavar="N",
                      help="stop after N world steps (default: run until Ctrl-C)")
    view.add_argument("--desktop", action="store_true",
                      help="MuJoCo's own viewer (mujoco.viewer.launch_passive) instead of the "
                           "web page; needs a display")
    view.set_defaults(func=lambda args: cmd_view(args, world_and_agent))
    return view


def _refuse(err: BaseException) -> SystemExit:
    return SystemExit(f"error: {err}")


def cmd_view(args: argparse.Namespace,
             world_and_agent: Callable[[argparse.Namespace], tuple[Any, Any]]) -> int:
    """Check what can be checked cheaply, build the world and the agent, then serve the
    page and run (or open MuJoCo's viewer) until Ctrl-C. 0, or 130 on Ctrl-C."""
    from mppi_gym.envs.registry import task_spec
    from mppi_gym.viewer.web import check_port, require_viser

    try:
        task_spec(args.id)
        if args.desktop:
            from mppi_gym.viewer.desktop import check_display

            check_display()
        else:
            require_viser()
            check_port(args.host, args.port)  # before the planner compiles
    except (ValueError, ImportError, RuntimeError) as err:
        raise _refuse(err) from None
    env, agent = world_and_agent(args)
    try:
        if args.desktop:
            from mppi_gym.viewer.desktop import run_desktop

            run_desktop(env, agent, args.seed, args.trace, args.steps)
            return 0
        return _serve(args, env, agent)
    except KeyboardInterrupt:
        print("\nstopped", file=sys.stderr)
        return 130
    finally:
        agent.close()
        env.close()


def _serve(args: argparse.Namespace, env: Any, agent: Any) -> int:
    from mppi_gym.viewer.controls import Controls
    from mppi_gym.viewer.session import ViewSession
    from mppi_gym.viewer.web import WebViewer

    try:
        viewer = WebViewer(agent.task, Controls(paused=args.paused), host=args.host,
                           port=args.port, trace=args.trace)
    except (ValueError, ImportError) as err:
        raise _refuse(err) from None
    try:
        print(f"{args.id}: MPPI (engine {agent.engine_name}, K={agent.config.num_samples}, "
              f"T={agent.config.horizon}) in the viewer; Ctrl-C stops", file=sys.stderr)
        print(viewer.url, flush=True)
        ViewSession(env, agent, viewer, seed=args.seed).run(max_steps=args.steps)
    finally:
        viewer.close()
    return 0


# --------------------------------------------------------------------------- run --viewer


def add_viewer_arguments(run: argparse.ArgumentParser) -> None:
    """``run``'s viewer options (with ``--realtime``)."""
    group = run.add_argument_group("viewer (with --realtime)")
    group.add_argument("--viewer", action="store_true",
                       help="show the run live in the web viewer (prints its URL; pause and "
                            "step are off in real time); needs pip install -e '.[viewer]'")
    group.add_argument("--viewer-port", type=port_number, default=None, metavar="P",
                       help=f"the viewer's port (default {DEFAULT_PORT}; 0: any free one)")


def check_viewer_arguments(args: argparse.Namespace) -> None:
    """``--viewer`` without ``--realtime``, or ``--viewer-port`` without ``--viewer``, is a
    mistake (SystemExit); so is a missing viser or a busy port, found before any work."""
    viewer = getattr(args, "viewer", False)
    if getattr(args, "viewer_port", None) is not None and not viewer:
        raise SystemExit("error: --viewer-port only applies with --viewer")
    if not viewer:
        return
    if not getattr(args, "realtime", False):
        raise SystemExit("error: --viewer applies with --realtime; to watch MPPI step by "
                         f"step, use `mppi-gym view {args.id}`")
    from mppi_gym.viewer.web import check_port, require_viser

    try:
        require_viser()
        check_port("127.0.0.1", _port(args))
    except (ValueError, ImportError) as err:
        raise _refuse(err) from None


def _port(args: argparse.Namespace) -> int:
    return DEFAULT_PORT if args.viewer_port is None else int(args.viewer_port)


@contextlib.contextmanager
def realtime_viewer(args: argparse.Namespace, env: Any, agent: Any
                    ) -> Iterator[Callable[[Any], None] | None]:
    """With ``--viewer``: serve the page (its URL on stdout) and yield a hook that attaches
    it to a :class:`~mppi_gym.realtime.RealtimeLoop` (``run_realtime(..., on_loop=hook)``);
    the server stops on exit. Without: yields None."""
    if not getattr(args, "viewer", False):
        yield None
        return
    from mppi_gym.viewer.session import RealtimeViewer
    from mppi_gym.viewer.web import WebViewer

    try:
        viewer = WebViewer(agent.task, port=_port(args), realtime=True)
    except (ValueError, ImportError) as err:
        agent.close()
        env.close()
        raise _refuse(err) from None
    try:
        print(viewer.url, flush=True)
        yield RealtimeViewer(env, agent, viewer).attach
    finally:
        viewer.close()
