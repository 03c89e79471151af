"""What the server keeps between requests: robots (cached by parameters), finished runs
(for the frames, the tension plot and the downloads), and the locks around them."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..params import RobotParams
from ..robot import ContinuumRobot
from .inputs import InputError, controller_gains, scenario_for

__all__ = ["Run", "get_run", "robot_for", "simulate_run", "warm_up"]

log = logging.getLogger("hrcr.app")

_ROBOTS: OrderedDict[RobotParams, ContinuumRobot] = OrderedDict()
_LOCK = threading.Lock()
_MPL_LOCK = threading.Lock()  # pyplot is not thread-safe; separate from the run lock
MAX_ROBOTS = 16
MAX_RUNS = 8


def robot_for(params: RobotParams) -> ContinuumRobot:
    """A (cached) robot for the parameters."""
    with _LOCK:
        rob = _ROBOTS.get(params)
        if rob is None:
            rob = ContinuumRobot(params)
            _ROBOTS[params] = rob
            while len(_ROBOTS) > MAX_ROBOTS:
                _ROBOTS.popitem(last=False)
        return rob


@dataclass
class Run:
    """One finished run of the app."""

    id: str
    scenario: object
    controller: str
    robot: ContinuumRobot
    result: object
    simulate_s: float
    frames: bytes = b""  # the packed animation geometry, served at FRAMES_URL + id


_RUNS: OrderedDict[str, Run] = OrderedDict()


def simulate_run(scenario: str, controller: str, gains: dict, params: RobotParams,
                 actuation=None, dob: bool = False) -> Run:
    """Simulate ``scenario`` with ``controller`` on the robot (with ``actuation``, an
    :class:`~hrcr.actuation.Actuation`, when given; with the disturbance observer at its
    default bandwidth when ``dob``); keep it for the page."""
    from dataclasses import replace

    from ..studies import run_scenario

    sc = scenario_for(scenario, params, actuation)
    if dob:
        from ..controllers.dob import DisturbanceObserver

        sc = replace(sc, dob=sc.dob or DisturbanceObserver())
    robot = robot_for(params)
    kw = controller_gains(controller, gains)
    t0 = time.perf_counter()
    res = run_scenario(sc, [controller], robot=robot, gains={controller: kw})[controller]
    dt = time.perf_counter() - t0
    run_ = Run(uuid.uuid4().hex[:12], sc, controller, robot, res, dt)
    with _LOCK:
        _RUNS[run_.id] = run_
        while len(_RUNS) > MAX_RUNS:
            _RUNS.popitem(last=False)
    return run_


def find_run(run_id) -> Run | None:
    """The run ``run_id`` if the server still has it."""
    with _LOCK:
        return _RUNS.get(run_id) if run_id else None


def get_run(run_id) -> Run:
    """The run ``run_id``; :class:`InputError` when there is none."""
    r = find_run(run_id)
    if r is None:
        raise InputError("no run to download: press Run first")
    return r


def warm_up() -> None:
    """Load the compiled kernels and the imports of a first run (a 0.1 s step with each
    controller, the metrics and trajectory modules, the tip IK of the task-space paths),
    so that the first Run is fast."""
    t0 = time.perf_counter()
    try:
        import scipy.interpolate  # noqa: F401  (task-space references)

        from ..scenario import load_scenario
        from ..studies import run_scenario
        from ..trajectories import solve_position_ik

        res = run_scenario(load_scenario("step").with_duration(0.1), ["pid", "flc", "smc"])
        res["smc"].metrics()
        robot = ContinuumRobot.paper()
        q = np.array([0.5, 0.0, 0.5, 0.0])
        # planar: φ is kept as guessed, so the guess moves θ only (a φ off the target's
        # plane would make the tip unreachable and the warm-up fail)
        solve_position_ik(robot, robot.tip(q), q + np.array([0.01, 0.0, 0.01, 0.0]),
                          planar=True)
    except Exception:  # a failed warm-up only costs time later
        log.exception("warm-up failed")
    log.info("warm-up done in %.2f s", time.perf_counter() - t0)
