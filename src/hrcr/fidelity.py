"""A plant finer than the controller's model: maps between a k-arc plant and a model with
fewer arcs (typically the paper's one arc per section).

The plant and the model describe the same physical sections
(:attr:`hrcr.params.RobotParams.section_of_arc`) and the same cables. A controller
designed on the model sees the model configuration whose section tips are the plant's
(the tips are what a real robot's sensors measure) and commands a generalised force of
the model; that force is realised, as on the real robot, by cable tensions (least-norm,
:func:`hrcr.actuation.allocate` on the model), and the same tensions act on the plant.

Example
-------
>>> import numpy as np, hrcr
>>> from hrcr.fidelity import model_configuration, plant_configuration
>>> plant = hrcr.ContinuumRobot.paper_consistent(2, arcs_per_section=5)
>>> model = hrcr.ContinuumRobot.paper_consistent(2)
>>> q = np.deg2rad([40.0, 30.0, 60.0, -45.0])
>>> bool(np.allclose(model_configuration(plant, model, plant_configuration(plant, model, q)), q))
True
"""

from __future__ import annotations

import numpy as np

from .kinematics import as_batch

__all__ = ["check_fidelity_pair", "closed_loop_rates", "measurement_map",
           "model_configuration", "model_velocity", "plant_configuration", "plant_torque",
           "split_map", "stable_step"]


def _check(plant, model) -> None:
    if plant.n_physical_sections != model.n_physical_sections:
        raise ValueError(
            f"plant has {plant.n_physical_sections} physical sections and model "
            f"{model.n_physical_sections}: they must describe the same robot")
    if plant.n_cables != model.n_cables:
        raise ValueError(f"plant has {plant.n_cables} cables and model {model.n_cables}")


def _split_matrix(fine, coarse) -> np.ndarray:
    """E (2N_fine, 2N_coarse): each coarse arc's θ shared over the fine arcs it covers in
    proportion to their lengths (equal curvature), its φ on the first of them. Both must
    have one arc per section, or the coarse one arc per section."""
    pf, pc = fine.params, coarse.params
    if pc.n_sections != pc.n_physical_sections:
        raise ValueError("plant_configuration needs a model with one arc per section")
    E = np.zeros((fine.n_q, coarse.n_q))
    Lc = coarse.lengths
    for a, p in enumerate(pf.section_of_arc):
        E[2 * a, 2 * p] = pf.sections[a].length / Lc[p]
        if a == 0 or pf.section_of_arc[a - 1] != p:
            E[2 * a + 1, 2 * p + 1] = 1.0
    return E


def plant_configuration(plant, model, q_model: np.ndarray) -> np.ndarray:
    """The plant configuration of the model's shape (one arc per section): each section's
    bending shared over its arcs by length, its φ on the first arc. (..., 2N_model) rad
    → (..., 2N_plant) rad; with :func:`model_configuration`, a round trip."""
    _check(plant, model)
    Q, shape = as_batch(q_model, model.n_q, "q_model")
    out = Q @ _split_matrix(plant, model).T
    return out.reshape(shape + (plant.n_q,))


def model_configuration(plant, model, q: np.ndarray) -> np.ndarray:
    """The model configuration whose section tips are the plant's physical section tips
    (the geometric IK of eq. 7–9 on the model). (..., 2N_plant) rad → (..., 2N_model)
    rad. Where the plant's shape is not piecewise constant curvature, the model's tips
    are the IK's, which need not equal the plant's (no error is raised)."""
    _check(plant, model)
    tips = plant.physical_section_tips(np.asarray(q, dtype=np.float64))
    if model.n_sections == model.n_physical_sections:
        return model.inverse_kinematics(tips, tol=np.inf)
    raise ValueError("model_configuration needs a model with one arc per section")


def model_velocity(plant, model, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """q̇ of the model that moves its section tips as the plant's move (least squares on
    the stacked tip Jacobians), for one configuration: q, qd (2N_plant,) → (2N_model,)
    rad/s."""
    _check(plant, model)
    q = np.asarray(q, dtype=np.float64)
    qm = model_configuration(plant, model, q)
    ends = list(plant.params.arc_ends)
    Jp = plant.jacobian(q).reshape(plant.n_sections, 3, plant.n_q)[ends].reshape(-1, plant.n_q)
    v = Jp @ np.asarray(qd, dtype=np.float64)
    return np.linalg.lstsq(model.jacobian(qm), v, rcond=None)[0]


def plant_torque(plant, model, q: np.ndarray, q_model: np.ndarray, tau_model: np.ndarray, *,
                 f_min: float | np.ndarray = 1.0, f_max: float | np.ndarray = np.inf,
                 routing: str = "through") -> tuple[np.ndarray, np.ndarray]:
    """The plant's generalised force when the model's command is realised by cables.

    Parameters
    ----------
    plant, model : ContinuumRobot
    q : (2N_plant,) rad — the plant's configuration.
    q_model : (2N_model,) rad — the configuration the controller saw.
    tau_model : (2N_model,) N·m — its command.
    f_min, f_max, routing : as in :func:`hrcr.actuation.allocate`.

    Returns
    -------
    tau : (2N_plant,) N·m — −(∂l/∂q)ᵀ f on the plant.
    tensions : (C,) N — the least-norm tensions that make tau_model on the model.
    """
    from .actuation import allocate

    _check(plant, model)
    a = allocate(model, q_model, tau_model, f_min=f_min, f_max=f_max, routing=routing)
    return plant.cable_torque(q, a.tensions, routing), a.tensions


# --- the fidelity gap in the closed loop (curvature coordinates) ------------------------


def check_fidelity_pair(plant, model) -> None:
    """Raise ValueError unless ``plant`` (k arcs per section) may run under a controller
    designed on ``model`` (one arc per section) in :func:`hrcr.simulate.simulate`: the same
    physical sections and cables, both in curvature coordinates."""
    _check(plant, model)
    if model.n_sections != model.n_physical_sections:
        raise ValueError(
            f"the controller's model has {model.n_sections} arcs for "
            f"{model.n_physical_sections} sections: a plant finer than the controller's "
            "model needs a model with one arc per section")
    if plant.coordinates != "curvature" or model.coordinates != "curvature":
        raise ValueError(
            f"plant coordinates = {plant.coordinates!r}, model coordinates = "
            f"{model.coordinates!r}: a plant with more arcs than the controller's model runs in "
            "curvature coordinates only (ContinuumRobot(params, coordinates='curvature'), "
            "rotational_ke = 'exact'); in angles φ of a near-straight arc is undefined")


def measurement_map(plant, model) -> np.ndarray:
    """P (2N_model, 2N_plant): the model coordinates the controller measures, κ_section =
    Σ κ_arc over the section's arcs (curvature coordinates, κ the bending-angle vector).

    Why this measurement: in curvature coordinates every cable's length is linear in the
    κ of the arcs it passes, l = Σ_arcs (l_a − r (κ_x cos β + κ_y sin β)), so a section's
    cable lengths (the motor encoders of a cable-driven robot) determine exactly Σ κ_arc
    of the section and nothing else. By the same virtual work, the generalised force of
    the section's tensions is the same on each of its arcs: a model command τ acts on the
    plant as Pᵀτ, exactly (the cable map of the plant is Pᵀ times the model's).
    """
    check_fidelity_pair(plant, model)
    P = np.zeros((model.n_q, plant.n_q))
    for a, p in enumerate(plant.params.section_of_arc):
        P[2 * p, 2 * a] = 1.0
        P[2 * p + 1, 2 * a + 1] = 1.0
    return P


def split_map(plant, model) -> np.ndarray:
    """E (2N_plant, 2N_model): a model configuration (κ per section) as the plant's with
    equal curvature along each section, κ_arc = κ_section · L_arc / L_section; P E = I
    (:func:`measurement_map`). Used for initial states given in model coordinates."""
    check_fidelity_pair(plant, model)
    E = np.zeros((plant.n_q, model.n_q))
    Lc = model.lengths
    for a, p in enumerate(plant.params.section_of_arc):
        w = plant.params.sections[a].length / Lc[p]
        E[2 * a, 2 * p] = w
        E[2 * a + 1, 2 * p + 1] = w
    return E


#: the largest |λ|·dt at which RK4 is taken to be stable here: a quarter of its limit on
#: the imaginary axis (2√2). The linearisation at rest misses the transient's velocity
#: terms: the 2-arc paper-consistent plant under the PID (max |λ| 725 1/s at straight)
#: diverged at dt = 1.67 ms (|λ|dt = 1.2) and runs at 1 ms, the same to 1e-6 rad as at 0.1
RK4_LAMBDA_DT = 0.7


def closed_loop_rates(plant, controller, q: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues (1/s) of the closed loop of ``plant`` under ``controller`` (designed on
    a model with fewer arcs), linearised at rest at the plant configuration q (default
    straight) with the reference held there: of the compiled loop's own right-hand side
    (:func:`hrcr.simulate.closed_loop_jacobian`: the law, its states and the disturbance
    observer as they run).

    Why it matters: the controller acts on the sections' Σκ with the model's inertia, but
    the plant can change a section's Σκ by bending its light distal arcs alone, so the
    loop's effective gains there are the model's inertia over the arc's — for the PID on
    the paper-consistent robot with 5 arcs per section about 1270 times the model's, a
    real mode at ~1e4 1/s that RK4 at the controller's 5–10 ms step does not survive.
    """
    from .simulate import closed_loop_jacobian

    return np.linalg.eigvals(closed_loop_jacobian(plant, controller, q))


def stable_step(plant, controller, q: np.ndarray | None = None) -> float:
    """The largest RK4 step (s) taken as stable for the closed loop of a finer plant:
    :data:`RK4_LAMBDA_DT` / max |λ| of :func:`closed_loop_rates`."""
    return RK4_LAMBDA_DT / float(np.max(np.abs(closed_loop_rates(plant, controller, q))))
