"""The numbers the paper reports, kept in the package so reports can stand beside them.

Source: "Modeling and Trajectory Tracking Control for a Multi-Section Continuum
Manipulator", Table 4 (step response, §7.1), §7.2 and the abstract.
"""

from __future__ import annotations

#: Table 4 — response of θ1 to the §7.1 step, per controller. The paper does not say
#: which settling band it used (ERRATA: its PID settling agrees with a 5 % band).
TABLE4: dict[str, dict[str, float]] = {
    "pid": {"overshoot_pct": 28.4, "rise_time_s": 0.45, "settling_time_s": 2.85},
    "flc": {"overshoot_pct": 0.0, "rise_time_s": 1.02, "settling_time_s": 1.56},
    "smc": {"overshoot_pct": 0.0, "rise_time_s": 0.59, "settling_time_s": 1.40},
}

#: §7.2: "SMC shows great tracking for the [sinusoidal] trajectory with an error of
#: less than 0.4 mm".
SINE_SMC_MAX_ERROR_MM = 0.4

#: Abstract: "the developed SMC outperforms ... PID and FLC in terms of robustness and
#: settling time (51% and 10.3%), respectively" — i.e. 1 − 1.40/2.85 and 1 − 1.40/1.56.
SETTLING_IMPROVEMENT_PCT: dict[str, float] = {"smc_vs_pid": 51.0, "smc_vs_flc": 10.3}

#: Table 2 — Amouri et al.'s PID gains (section 6).
AMOURI_GAINS = {"kp": 2.8, "ki": 0.004, "kd": 0.38}
