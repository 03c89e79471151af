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

__all__ = ["model_configuration", "model_velocity", "plant_configuration", "plant_torque"]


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
