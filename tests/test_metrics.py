"""hrcr.metrics.step_info against python-control's step_info, which it replaces on the hot
paths (the import of python-control alone takes ~1.2 s): the same three figures, bit for
bit, on random responses (rising, falling, never rising, never settling) and on the
simulated step responses of §7.1."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hrcr
from hrcr.controllers import make
from hrcr.metrics import step_info, step_metrics
from hrcr.scenario import load_scenario
from hrcr.simulate import simulate
from hrcr.trajectories import StepReference


def _control(t, y, yfinal, band):
    """python-control's (overshoot, rise, settling), NaN where it raises IndexError (it
    does when the response never reaches a rise limit)."""
    try:
        info = control.step_info(y, T=t, yfinal=yfinal, SettlingTimeThreshold=band,
                                 RiseTimeLimits=(0.1, 0.9))
    except IndexError:
        return math.nan, math.nan, math.nan
    return info["Overshoot"], info["RiseTime"], info["SettlingTime"]


def _same(a, b):
    assert len(a) == len(b)
    for u, v in zip(a, b, strict=True):
        assert (math.isnan(u) and math.isnan(v)) or u == v, (a, b)


@settings(derandomize=True, max_examples=300, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), yfinal=st.floats(-5, 5).filter(lambda v: abs(v) > 1e-3),
       band=st.sampled_from([0.02, 0.05, 0.1]), n=st.integers(2, 400),
       kind=st.sampled_from(["second_order", "noise", "ramp", "flat"]))
def test_step_info_is_python_controls(seed, yfinal, band, n, kind):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 10, n)) if kind == "noise" else np.linspace(0, 10, n)
    if kind == "second_order":
        z, w = rng.uniform(0.05, 1.5), rng.uniform(0.3, 5)
        y = yfinal * (1 - np.exp(-z * w * t) * np.cos(w * np.sqrt(abs(1 - z * z)) * t))
    elif kind == "noise":
        y = yfinal * rng.normal(0.8, 0.4, n)
    elif kind == "ramp":
        y = yfinal * rng.uniform(0.0, 1.2) * t / 10
    else:
        y = np.zeros(n)
    _same(step_info(t, y, yfinal, band), _control(t, y, yfinal, band))


@pytest.mark.parametrize("yfinal", [1.0, -2.0])
def test_step_info_on_thresholds_and_nan(yfinal):
    """Samples exactly on the 10 % / 90 % limits and on the band edge, and NaN samples
    (counted inside the band, as python-control does)."""
    t = np.linspace(0.0, 1.0, 11)
    base = np.array([0.0, 0.1, 0.5, 0.9, 1.2, 1.02, 0.98, 1.0, 1.05, 1.0, 1.0])
    for y in (base, np.where(np.arange(11) == 6, np.nan, base), base * 0.95):
        for band in (0.02, 0.05):
            _same(step_info(t, yfinal * y, yfinal, band), _control(t, yfinal * y, yfinal, band))


@pytest.mark.parametrize("name", ["pid", "flc", "smc"])
def test_step_info_on_the_simulated_step(name):
    sc = load_scenario("step")
    robot = hrcr.ContinuumRobot(sc.robot)
    r = simulate(robot, make(name, robot), StepReference(sc.step["q_target"]), t_final=4.0,
                 q0=sc.step["q0"])
    for j in range(robot.n_q):
        y = r.q[:, j] - r.q[0, j]
        yf = sc.step["q_target"][j] - r.q[0, j]
        if yf == 0.0:
            continue
        for band in (0.02, 0.05):
            _same(step_info(r.t, y, yf, band), _control(r.t, y, yf, band))
    m = step_metrics(r.t, r.q[:, 0], sc.step["q_target"][0])
    assert m["rise_time_s"] is not None and m["overshoot_pct"] >= 0.0


@pytest.mark.parametrize("bad", [0.0, math.nan, math.inf])
def test_step_info_needs_a_final_value(bad):
    with pytest.raises(ValueError, match="finite nonzero yfinal"):
        step_info(np.arange(3.0), np.ones(3), bad)
