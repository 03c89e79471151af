"""Tests of the fuzzy-logic controller core (paper section 5.2, Tables 1 and 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrcr.controllers.fuzzy_engine import (
    E_TERMS,
    EDOT_TERMS,
    RULES,
    U_TERMS,
    FuzzySets,
    flc_eval,
    flc_output,
    membership,
    skfuzzy_reference,
)
from hrcr.controllers.fuzzy_tuning import (
    STUDY_STEPS_DEG,
    TARGET,
    simulate_step,
    step_metrics,
)

TUNED = FuzzySets.paper_tuned()

# ---------------------------------------------------------------------- (a) Table 1


def test_rule_table_matches_table_1() -> None:
    table_1 = [
        # NB    NM    Z     PM    PB
        ["L", "L", "L", "M", "M"],  # DB
        ["L", "SL", "SL", "SH", "SH"],  # DM
        ["SL", "SL", "M", "SH", "SH"],  # M
        ["SL", "SL", "SH", "SH", "H"],  # IM
        ["M", "M", "H", "H", "H"],  # IB
    ]
    assert E_TERMS == ("NB", "NM", "Z", "PM", "PB")
    assert EDOT_TERMS == ("DB", "DM", "M", "IM", "IB")
    assert U_TERMS == ("L", "SL", "M", "SH", "H")
    assert RULES.shape == (5, 5)
    assert np.issubdtype(RULES.dtype, np.integer)
    assert [[U_TERMS[k] for k in row] for row in RULES] == table_1


# ------------------------------------------------------ independent reference checks


def _brute_force(sets: FuzzySets, e: float, edot: float, n: int = 400_001) -> float:
    """Mamdani centroid on a fine grid with numpy (trapezoidal rule)."""
    x = np.clip(sets.k_e * e, -1, 1)
    v = np.clip(sets.k_edot * edot, -1, 1)
    mu_e = membership(x, "e", sets)
    mu_v = membership(v, "edot", sets)
    lam = np.zeros(5)
    for i in range(5):
        for j in range(5):
            lam[RULES[i, j]] = max(lam[RULES[i, j]], min(mu_v[i], mu_e[j]))
    y = np.linspace(-1.0, 1.0, n)
    agg = np.max(np.minimum(lam[:, None], membership(y, "u", sets)), axis=0)
    return sets.k_u * np.trapezoid(agg * y, y) / np.trapezoid(agg, y)


@pytest.mark.parametrize(
    "sets",
    [
        TUNED,
        FuzzySets(
            e_peaks=(-1, -0.7, -0.1, 0.3, 0.8),
            edot_peaks=(-0.9, -0.2, 0.1, 0.5, 1),
            u_peaks=(-1, -0.6, 0.05, 0.2, 1),
            k_e=1.3,
            k_edot=0.7,
            k_u=2.0,
        ),
    ],
    ids=["tuned", "asymmetric"],
)
def test_exact_centroid_against_fine_grid(sets: FuzzySets) -> None:
    rng = np.random.default_rng(1)
    for e, edot in rng.uniform(-1.5, 1.5, size=(25, 2)) / [sets.k_e, sets.k_edot]:
        # trapezoidal rule on a 5e-6 grid: error O(k_u * 1e-9)
        assert flc_eval(e, edot, *sets.kernel_args()) == pytest.approx(
            _brute_force(sets, e, edot), abs=1e-7 * sets.k_u
        )


# ---------------------------------------------------------------- (b) scikit-fuzzy


def _skfuzzy_sim(sets: FuzzySets, dx: float = 1e-3):
    """Same sets on skfuzzy universes of step dx (normalised) in physical units."""
    pytest.importorskip("skfuzzy")
    return skfuzzy_reference(sets, dx)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_against_skfuzzy() -> None:
    """Agreement with skfuzzy.control within its universe-discretisation bound.

    With all set vertices on the skfuzzy grid (the tuned peaks lie on a 1e-3
    grid) skfuzzy's input memberships are exact, and its consequent universe is
    upsampled with the clip points, so its only error is at the kinks where
    pieces of two *adjacent* clipped output sets cross inside a grid cell (at
    most one per adjacent pair, N <= 4).  There the chord over-estimates the
    aggregate by a triangle of area <= |ds| dx^2 / 8 with |ds| <= 2 / w
    (w = smallest peak spacing), so the area error is dA <= N dx^2 / (4 w) =
    dx^2 / w.  The centroid moves by <= max|y - c| dA / A <= 2 dA / A, and since
    the input sets are partitions of unity some rule fires at >= 0.5, so
    A >= 0.375 w.  Hence |du| <= k_u * 5.34 dx^2 / w^2 (+ rounding).
    """
    dx = 1e-3
    sim = _skfuzzy_sim(TUNED, dx)
    w = float(np.min(np.diff(TUNED.u_peaks)))
    bound = TUNED.k_u * 5.34 * dx**2 / w**2 + 1e-9
    # grid: 9 x 9 points over 1.4x the unsaturated range (saturated ones included) + origin
    pts = [(0.0, 0.0)]
    for x in np.linspace(-1.4, 1.4, 9):
        for v in np.linspace(-1.4, 1.4, 9):
            pts.append((x / TUNED.k_e, v / TUNED.k_edot))
    worst = 0.0
    for e, edot in pts:
        sim.input["e"] = e
        sim.input["edot"] = edot
        sim.compute()
        ref = sim.output["u"]
        ours = flc_eval(e, edot, *TUNED.kernel_args())
        worst = max(worst, abs(ours - ref))
        assert abs(ours - ref) <= bound, (e, edot, ours, ref, bound)
    assert worst < bound


# ------------------------------------------------------------------- (c) symmetry


def test_rule_table_point_symmetric() -> None:
    # e -> -e (columns reversed), edot -> -edot (rows reversed), L<->H, SL<->SH, M<->M
    assert np.array_equal(RULES[::-1, ::-1], 4 - RULES)


def test_tuned_sets_symmetric_and_output_odd() -> None:
    assert TUNED.is_symmetric
    args = TUNED.kernel_args()
    assert flc_eval(0.0, 0.0, *args) == 0.0
    rng = np.random.default_rng(2)
    pts = rng.uniform(-3.0, 3.0, size=(500, 2))
    fwd = flc_output(pts[:, 0], pts[:, 1], TUNED)
    bwd = flc_output(-pts[:, 0], -pts[:, 1], TUNED)
    np.testing.assert_array_equal(fwd, -bwd)  # bitwise
    # the sign of the command follows e on the e axis: restoring, no dead zone
    e = np.linspace(1e-6, 3.0, 300)
    assert np.all(flc_output(e, 0.0, TUNED) > 0.0)


def test_wrappers() -> None:
    e = np.linspace(-2, 2, 12).reshape(3, 4)
    out = flc_output(e, 0.1, TUNED)
    assert out.shape == (3, 4)
    assert out[1, 2] == flc_eval(e[1, 2], 0.1, *TUNED.kernel_args())
    assert math.isnan(flc_eval(math.nan, 0.0, *TUNED.kernel_args()))
    x = np.linspace(-1, 1, 101)
    for which in ("e", "edot", "u"):
        mu = membership(x, which, TUNED)
        assert mu.shape == (5, 101)
        np.testing.assert_allclose(mu.sum(axis=0), 1.0, atol=1e-12)  # partitions of unity
    # saturation: beyond 1/k the command no longer changes
    big = flc_output([2.0 / TUNED.k_e, 5.0 / TUNED.k_e], 0.0, TUNED)
    assert big[0] == big[1]


# -------------------------------------------------------------- (d) closed loop


def test_closed_loop_theta1_step_matches_table_4() -> None:
    q0, qd = (math.radians(v) for v in STUDY_STEPS_DEG["theta1"])
    t, q, _ = simulate_step(TUNED, q0, qd, t_end=10.0, dt=1e-3)
    m = step_metrics(t, q, qd)
    assert m["overshoot"] <= TARGET["overshoot"] + 1.0
    assert abs(m["rise_time"] - TARGET["rise_time"]) <= 0.2
    assert abs(m["settling_time_2"] - TARGET["settling_time"]) <= 0.3
    # documented values (fuzzy_tuning docstring)
    assert m["overshoot"] == 0.0
    assert m["rise_time"] == pytest.approx(1.020, abs=2e-3)
    assert m["settling_time_2"] == pytest.approx(1.558, abs=2e-3)
    assert m["settling_time_5"] == pytest.approx(1.358, abs=2e-3)


@pytest.mark.parametrize("name", list(STUDY_STEPS_DEG))
def test_study_steps_reach_zero_error(name: str) -> None:
    q0, qd = (math.radians(v) for v in STUDY_STEPS_DEG[name])
    _, q, _ = simulate_step(TUNED, q0, qd, t_end=10.0, dt=1e-3)
    assert abs(math.degrees(qd - q[-1])) < 0.01
    assert np.max(q) <= qd * 1.01


# ---------------------------------------------------------------- (e) validation


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("e_peaks", (-1.0, -0.5, 0.0, 0.5)),
        ("e_peaks", (-1.0, 0.5, 0.0, 0.5, 1.0)),
        ("edot_peaks", (-1.0, -0.5, 0.0, 0.5, 1.5)),
        ("u_peaks", (-1.0, -0.5, math.nan, 0.5, 1.0)),
        ("u_peaks", "abc"),
        ("k_e", 0.0),
        ("k_edot", -1.0),
        ("k_u", math.inf),
        ("k_u", "x"),
    ],
)
def test_bad_sets_raise_naming_field(field: str, value: object) -> None:
    kwargs = {
        "e_peaks": TUNED.e_peaks,
        "edot_peaks": TUNED.edot_peaks,
        "u_peaks": TUNED.u_peaks,
        "k_e": TUNED.k_e,
        "k_edot": TUNED.k_edot,
        "k_u": TUNED.k_u,
    }
    kwargs[field] = value
    with pytest.raises(ValueError, match=rf"^{field} ") as info:
        FuzzySets(**kwargs)  # type: ignore[arg-type]
    assert repr(value)[:3] in str(info.value)


def test_membership_bad_which() -> None:
    with pytest.raises(ValueError, match="which"):
        membership(0.0, "x", TUNED)  # type: ignore[arg-type]
