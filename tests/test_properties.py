"""Property tests (issue 11, §3): random robot and scenario files, extreme configurations,
IK round trips and result files. hypothesis with a fixed seed (``derandomize``) and small
example counts, so that a failure reproduces and the whole file runs in seconds."""

from __future__ import annotations

import math
import re
import tomllib
from importlib import resources

import numpy as np
import pytest
import tomli_w

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from hrcr import ContinuumRobot  # noqa: E402
from hrcr.params import load_robot, paper, robot_to_dict  # noqa: E402
from hrcr.result import Result  # noqa: E402
from hrcr.scenario import load_scenario  # noqa: E402

SETTINGS = settings(derandomize=True, deadline=5000, max_examples=60, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

# --------------------------------------------------------------------------- file mutations

OPS = ("delete", "add", "rename", "string", "list", "nan", "inf", "huge", "negative", "bool",
       "table")


def _leaves(d, path=()):
    """Every (path, key as written) of a parsed TOML document: tables, keys, list items."""
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append((path + (k,), k))
            out += _leaves(v, path + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.append((path + (i,), path[-1]))
            if isinstance(v, dict):
                out += _leaves(v, path + (i,))
    return out


def _mutate(doc, path, op):
    """A mutated deep copy of ``doc`` and the key (as written) that the error must name."""
    import copy

    d = copy.deepcopy(doc)
    parent = d
    for p in path[:-1]:
        parent = parent[p]
    last = path[-1]
    key = last if isinstance(last, str) else path[-2]
    old = parent[last]
    if op == "delete":
        if isinstance(parent, list):
            parent.pop(last)
        else:
            del parent[last]
    elif op == "add":
        target = old if isinstance(old, dict) else parent
        if not isinstance(target, dict):
            return None, None
        target["no_such_key_m"] = 1.0
        key = "no_such_key_m"
    elif op == "rename":
        if isinstance(parent, list):
            return None, None
        parent[f"{last}x"] = parent.pop(last)
        key = f"{last}x"
    else:
        num = old if isinstance(old, int | float) and not isinstance(old, bool) else 1.0
        parent[last] = {
            "string": "abc", "list": [old], "nan": math.nan, "inf": math.inf, "huge": 1e300,
            "negative": -num if num else -1.0, "bool": True, "table": {"a": 1},
        }[op]
    return d, key


# a change that breaks a rule between keys may be reported at the other key
_RELATED = {"sections": ("damping_n_m_s_per_rad",)}


def _named(msg: str, key) -> bool:
    return any(k in msg for k in (str(key), *_RELATED.get(key, ())))



ROBOT_DOC = robot_to_dict(paper())
# a heterogeneous two-section robot with damping per coordinate: more keys to break
ROBOT_DOC2 = robot_to_dict(paper(2))
ROBOT_DOC2["damping_n_m_s_per_rad"] = [0.1, 0.0, 0.2, 0.0]
ROBOT_DOC2["sections"][1]["length_m"] = 0.4
ROBOT_DOC2["sections"][1]["disk_spacing_m"] = 0.08
ROBOT_LEAVES = [(0, p, k) for p, k in _leaves(ROBOT_DOC)] + \
    [(1, p, k) for p, k in _leaves(ROBOT_DOC2)]


def _spd_and_finite(robot: ContinuumRobot) -> None:
    q = np.tile([0.7, 0.4], robot.n_sections)
    M = robot.mass_matrix(q)
    assert np.all(np.isfinite(M)) and np.all(np.isfinite(robot.gravity(q)))
    np.linalg.cholesky(M)  # SPD


@settings(SETTINGS, max_examples=200)
@given(leaf=st.sampled_from(ROBOT_LEAVES), op=st.sampled_from(OPS))
def test_mutated_robot_file_loads_or_names_the_key(tmp_path_factory, leaf, op):
    which, path, _ = leaf
    doc, key = _mutate((ROBOT_DOC, ROBOT_DOC2)[which], path, op)
    if doc is None:
        return
    f = tmp_path_factory.mktemp("robot") / "robot.toml"
    f.write_text(tomli_w.dumps(doc))
    try:
        params = load_robot(f)
    except ValueError as exc:
        msg = str(exc)
        assert str(f) in msg, msg
        assert _named(msg, key), (key, msg)
        assert "np.float64" not in msg and "np.int64" not in msg
        return
    _spd_and_finite(ContinuumRobot(params))


SCENARIOS = {name: tomllib.loads((resources.files("hrcr") / "scenarios" / f"{name}.toml")
                                 .read_text()) for name in ("step", "circle", "sine", "helix")}
SCENARIO_LEAVES = [(name, p, k) for name, doc in SCENARIOS.items() for p, k in _leaves(doc)]


@settings(SETTINGS, max_examples=200)
@given(leaf=st.sampled_from(SCENARIO_LEAVES), op=st.sampled_from(OPS))
def test_mutated_scenario_file_loads_and_runs_or_names_the_key(tmp_path_factory, leaf, op):
    """Load errors name the key; a scenario that loads is refused (ValueError) or runs to
    a finite result (step: a short closed loop; paths: the task-space path)."""
    from hrcr.studies import check_scenario, run_scenario
    from hrcr.trajectories import path_from_scenario

    name, path, _ = leaf
    doc, key = _mutate(SCENARIOS[name], path, op)
    if doc is None:
        return
    f = tmp_path_factory.mktemp("scenario") / "s.toml"
    f.write_text(tomli_w.dumps(doc))
    try:
        sc = load_scenario(f)
    except ValueError as exc:
        msg = str(exc)
        assert str(f) in msg, msg
        assert _named(msg, key) or (op == "delete" and key in ("robot", "step", "path")), \
            (key, msg)
        assert "np.float64" not in msg and "np.int64" not in msg
        return
    try:
        check_scenario(sc, sc.controllers[:1])
        if sc.kind == "step":
            dt = sc.dt or 5e-3
            res = run_scenario(sc.with_duration(4 * dt), sc.controllers[:1])
            assert all(np.all(np.isfinite(r.q)) for r in res.values())
        else:
            p, v, a = path_from_scenario(sc).evaluate(np.linspace(0, sc.t_final, 7))
            assert np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))
    except ValueError:
        pass  # refused with a message (e.g. the memory of the run, a path out of reach)


# --------------------------------------------------------------------------- the model

EXTREME_THETA = [0.0, 1e-300, -1e-300, 1e-12, 2 * np.pi - 1e-9, 2 * np.pi - 1e-15, np.pi,
                 -3.0, 50.0, -400.0]
EXTREME_PHI = [0.0, 1e-300, np.pi, -np.pi, 1e3, -1e6, 1e12]


@SETTINGS
@given(th=st.lists(st.sampled_from(EXTREME_THETA) | st.floats(-20, 20), min_size=2,
                   max_size=2),
       ph=st.lists(st.sampled_from(EXTREME_PHI) | st.floats(-1e3, 1e3), min_size=2,
                   max_size=2),
       qd=st.lists(st.floats(-5, 5), min_size=4, max_size=4),
       tau=st.lists(st.floats(-50, 50), min_size=4, max_size=4))
def test_model_at_extreme_configurations(th, ph, qd, tau):
    """θ = 0 exactly, ±1e-300, near 2π, large |θ|, huge φ: finite M, C, G, M SPD and
    symmetric, and forward ∘ inverse dynamics is the identity."""
    r = ContinuumRobot.paper(2)
    q = np.array([th[0], ph[0], th[1], ph[1]])
    qd, tau = np.array(qd), np.array(tau)
    M = r.mass_matrix(q)
    assert np.all(np.isfinite(M)) and np.array_equal(M, M.T)
    np.linalg.cholesky(M)
    if np.abs(q[0::2]).max() <= 8 * np.pi:
        assert np.all(np.isfinite(r.coriolis_matrix(q, qd)))
    else:  # the arc-length quadrature is exact up to 8π (64 nodes): refused beyond, by name
        with pytest.raises(ValueError, match="quadrature is exact for"):
            r.coriolis_matrix(q, qd)
    assert np.all(np.isfinite(r.gravity(q)))
    qdd = r.forward_dynamics(q, qd, tau)
    assert np.all(np.isfinite(qdd))
    back = r.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(back, tau, rtol=1e-9, atol=1e-9 * (1 + np.abs(tau).max()))


@pytest.mark.parametrize("phi", [1e6, 1e12])
def test_coriolis_periodic_in_phi_at_huge_phi(phi):
    r = ContinuumRobot.paper(2)
    q = np.array([0.6, phi, 0.9, -phi])
    q_red = q.copy()
    q_red[1::2] = np.mod(q[1::2], 2 * np.pi)
    qd = np.array([0.3, -0.2, 0.1, 0.5])
    np.testing.assert_allclose(r.coriolis_matrix(q, qd), r.coriolis_matrix(q_red, qd),
                               rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- IK


@SETTINGS
@given(q=st.lists(st.floats(0, 2 * np.pi, exclude_max=True), min_size=3, max_size=3),
       phi=st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3))
def test_ik_round_trip(q, phi):
    r = ContinuumRobot.paper(3)
    qq = np.ravel(np.column_stack([q, phi]))
    tips = r.section_tips(qq)
    back = r.inverse_kinematics(tips)
    assert np.all((back[0::2] >= 0) & (back[0::2] < 2 * np.pi))
    np.testing.assert_allclose(r.section_tips(back), tips, atol=1e-9)


@SETTINGS
@given(tips=st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6)
    .map(lambda v: np.array(v).reshape(2, 3)),
    st.integers(1, 7).filter(lambda n: n != 6).map(lambda n: np.zeros(n)),
    st.floats(1.1, 1e6).map(lambda d: np.array([[0.0, 0.0, d], [0.0, 0.0, 2 * d]]))))
def test_garbage_tips_raise_naming_tips(tips):
    r = ContinuumRobot.paper(2)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # tips of 1e308 m overflow |·|
            q = r.inverse_kinematics(tips)
    except ValueError as exc:
        assert re.search(r"\btips\b", str(exc)), str(exc)
        return
    np.testing.assert_allclose(r.section_tips(q), tips, atol=1e-9)  # finite and reachable


def test_position_ik_unreachable_raises_naming_point_and_residual():
    from hrcr.trajectories import solve_position_ik

    r = ContinuumRobot.paper(2)
    with pytest.raises(ValueError, match=r"tip point \[3\.0, 0\.0, 0\.0\] m: residual "
                                         r"[0-9.e+-]+ m > 1e-07 m"):
        solve_position_ik(r, np.array([3.0, 0.0, 0.0]), np.array([0.5, 0.0, 0.5, 0.0]))
    q, err = solve_position_ik(r, r.tip(np.array([0.4, 0.1, 0.8, -0.3])),
                               np.array([0.5, 0.0, 0.5, 0.0]))
    assert err < 1e-10 and np.all(np.abs(q) < 10)


# --------------------------------------------------------------------------- result files

NAME = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
               min_size=0, max_size=8)
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def results(draw):
    T = draw(st.integers(0, 5))
    n = 2 * draw(st.integers(1, 2))
    S = draw(st.integers(0, 3))
    coords = draw(st.lists(NAME, min_size=n, max_size=n))
    states = draw(st.lists(NAME, min_size=S, max_size=S))

    def arr(*shape):
        return np.array(draw(st.lists(FLOATS, min_size=int(np.prod(shape)),
                                      max_size=int(np.prod(shape)))),
                        dtype=np.float64).reshape(shape)

    tip_ref = arr(T, 3) if draw(st.booleans()) else None
    return Result(t=arr(T), q=arr(T, n), qd=arr(T, n), q_ref=arr(T, n), qd_ref=arr(T, n),
                  qdd_ref=arr(T, n), tau=arr(T, n), states=arr(T, S), tips=arr(T, n // 2, 3),
                  state_names=states, coordinates=coords,
                  meta={"controller": draw(NAME), "x": draw(st.integers(-5, 5))},
                  tip_ref=tip_ref)


def _same(a: Result, b: Result) -> None:
    from hrcr.result import FIELDS

    for f in FIELDS:
        x, y = getattr(a, f.name), getattr(b, f.name)
        if x is None:
            assert y is None, f.name
            continue
        assert x.shape == y.shape, f.name
        np.testing.assert_array_equal(x, y, err_msg=f.name)  # %.17g is exact
    assert a.coordinates == b.coordinates and a.state_names == b.state_names
    assert a.meta == b.meta


@SETTINGS
@given(res=results(), suffix=st.sampled_from([".npz", ".csv"]))
def test_result_save_load_round_trip(tmp_path_factory, res, suffix):
    path = tmp_path_factory.mktemp("res") / f"r{suffix}"
    try:
        res.save(path)
    except ValueError as exc:  # only CSV refuses names, and it says which
        assert suffix == ".csv" and ("name" in str(exc)), str(exc)
        return
    _same(res, Result.load(path))


@SETTINGS
@given(res=results(), cut=st.integers(1, 3))
def test_truncated_csv_is_refused(tmp_path_factory, res, cut):
    path = tmp_path_factory.mktemp("res") / "r.csv"
    try:
        res.save(path)
    except ValueError:
        return
    lines = path.read_bytes().split(b"\n")[:-1]  # only \n ends a row (names may hold \x85)
    if len(lines) - 2 < cut:
        return
    path.write_bytes(b"\n".join(lines[:-cut]) + b"\n")
    with pytest.raises(ValueError, match=r"r\.csv has \d+ data rows, its first line records"):
        Result.load(path)


@pytest.mark.parametrize("eps", [1e-4, 1e-6, 1e-8, 1e-9, 1e-10, 1e-12, 1e-15])
@pytest.mark.parametrize("phi", [0.0, 0.3, -2.0])
def test_ik_near_two_pi(eps, phi):
    """Tips within 1e-8 rad (and closer) of θ = 2π are accepted and reconstructed."""
    r = ContinuumRobot.paper(2)
    q = np.array([2 * np.pi - eps, phi, 1.0, 0.2])
    tips = r.section_tips(q)
    back = r.inverse_kinematics(tips)
    assert 2 * np.pi - 1e-3 < back[0] < 2 * np.pi
    np.testing.assert_allclose(r.section_tips(back), tips, atol=1e-9)
