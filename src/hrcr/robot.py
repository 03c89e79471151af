"""The public robot object: kinematics and dynamics of one robot description.

Example
-------
>>> import numpy as np, hrcr
>>> robot = hrcr.ContinuumRobot.paper()
>>> robot.n_sections, robot.n_q
(2, 4)
>>> robot.section_tips(np.zeros(4)).round(3)
array([[0. , 0. , 0.5],
       [0. , 0. , 1. ]])
"""

from __future__ import annotations

from dataclasses import replace

import numba
import numpy as np

from . import actuation as act
from . import kinematics as kin
from .dynamics.model import (
    ModelArrays,
    batch_forward,
    batch_forward_parallel,
    batch_terms,
    flatten,
    pack,
    strict_forward_one,
)
from .params import RobotParams, paper, paper_consistent

__all__ = ["ContinuumRobot"]

#: batches at least this large run ``forward_dynamics`` on all of numba's threads
PARALLEL_MIN_BATCH = 256


class ContinuumRobot:
    """Kinematics and dynamics of a multi-section PCC continuum robot.

    Parameters
    ----------
    params : RobotParams
        The robot description (see :mod:`hrcr.params`).
    coordinates : "angles" or "curvature"
        "angles" (default, the paper's): q = [θ1, φ1, …, θN, φN] (rad), φ_i measured from
        the previous section's twisted frame. "curvature": q = [κ1x, κ1y, …] (rad), the
        bending vectors κ_i = θ_i(cos Φ_i, sin Φ_i), Φ_i = Σ_{k≤i} φ_k, in which the model
        is smooth through the straight configuration; needs
        ``params.rotational_ke == "exact"``. Convert with :meth:`to_curvature`,
        :meth:`from_curvature` (and :func:`hrcr.kinematics.curvature_jacobian`).

    Notes
    -----
    Every method accepts one configuration ``(2N,)`` or a batch ``(..., 2N)`` in the
    robot's coordinates and returns arrays with the same leading axes. The evaluations
    that integrate along the arc at Gauss–Legendre nodes (``coriolis_matrix``, and every
    term in curvature coordinates or with the exact rotational energy) are exact to
    rounding for bending angles |θ_i| ≤ 2π·n/16 with n nodes (``quadrature_nodes``,
    default 16). Beyond, these methods take more nodes for that call, up to 64 (|θ| ≤ 8π),
    and raise ValueError past that. (:func:`hrcr.simulate.simulate` uses the robot's own
    ``arrays``.)
    """

    #: |θ_i| (rad) per Gauss–Legendre node up to which the quadrature is exact to rounding
    RANGE_PER_NODE = 2.0 * np.pi / 16
    MAX_NODES = 64

    def __init__(self, params: RobotParams, coordinates: str = "angles") -> None:
        if not isinstance(params, RobotParams):
            raise TypeError(f"params must be a RobotParams, got {type(params).__name__}")
        self.params = params
        self.arrays: ModelArrays = pack(params, coordinates)
        self.coordinates = coordinates
        self._L = self.arrays.length
        self._cables: dict[str, act.CableArrays] = {}

    # --- construction ---------------------------------------------------------------
    @classmethod
    def paper(cls, n_sections: int = 2, arcs_per_section: int = 1) -> ContinuumRobot:
        """Table 3 robot (:func:`hrcr.params.paper`) with ``n_sections`` sections, each
        modelled by ``arcs_per_section`` constant-curvature arcs."""
        return cls(paper(n_sections, arcs_per_section))

    @classmethod
    def paper_consistent(cls, n_sections: int = 2, arcs_per_section: int = 1) -> ContinuumRobot:
        """Table 3 robot with A_P consistent with I_P (:func:`hrcr.params.paper_consistent`)."""
        return cls(paper_consistent(n_sections, arcs_per_section))

    def __repr__(self) -> str:
        extra = "" if self.coordinates == "angles" else f", coordinates={self.coordinates!r}"
        return f"ContinuumRobot(n_sections={self.n_sections}, mass={self.mass:.4g} kg{extra})"

    @property
    def _quadrature(self) -> bool:
        """Whether M, h and G are evaluated point by point (see the class notes)."""
        return self.arrays.coords != 0 or self.arrays.rot_exact != 0

    def _arrays_for(self, Q: np.ndarray) -> ModelArrays:
        """The arrays whose quadrature is exact for every |θ_i| in the (B, 2N) batch Q:
        the robot's own, or a copy with more nodes; ValueError beyond 64 nodes."""
        if self.arrays.coords == 1:
            th = np.hypot(Q[:, 0::2], Q[:, 1::2])
        else:
            th = np.abs(Q[:, 0::2])
        top = float(th.max()) if th.size else 0.0
        nodes = self.params.quadrature_nodes
        if top <= self.RANGE_PER_NODE * nodes:
            return self.arrays
        need = int(np.ceil(top / self.RANGE_PER_NODE))
        if need > self.MAX_NODES:
            b, i = np.unravel_index(int(np.argmax(th)), th.shape)
            raise ValueError(
                f"|theta{i + 1}| = {th[b, i]:.6g} rad (batch index {b}) is invalid: the "
                f"arc-length quadrature is exact for |θ| <= 8π (64 nodes)"
            )
        cache = self.__dict__.setdefault("_more_nodes", {})
        if need not in cache:
            cache[need] = pack(replace(self.params, quadrature_nodes=need), self.coordinates)
        return cache[need]

    # --- coordinates ----------------------------------------------------------------
    @staticmethod
    def to_curvature(q: np.ndarray) -> np.ndarray:
        """Angles [θ1, φ1, …] → curvature coordinates [κ1x, κ1y, …], (..., 2N) rad
        (:func:`hrcr.kinematics.to_curvature`)."""
        return kin.to_curvature(q)

    @staticmethod
    def from_curvature(kappa: np.ndarray) -> np.ndarray:
        """Curvature coordinates → angles, θ_i ≥ 0, φ_i ∈ (−π, π], φ_i = 0 where θ_i = 0,
        (..., 2N) rad (:func:`hrcr.kinematics.from_curvature`)."""
        return kin.from_curvature(kappa)

    @property
    def n_sections(self) -> int:
        """Number of model sections N (arcs; the physical sections when each is one arc)."""
        return self.params.n_sections

    @property
    def n_physical_sections(self) -> int:
        """Number of physical sections (:attr:`hrcr.params.RobotParams.section_of_arc`)."""
        return self.params.n_physical_sections

    @property
    def section_of_arc(self) -> tuple[int, ...]:
        """Physical section (0-based) of each of the N model sections (arcs)."""
        return self.params.section_of_arc

    @property
    def n_q(self) -> int:
        """Number of generalised coordinates, 2N."""
        return 2 * self.n_sections

    @property
    def lengths(self) -> np.ndarray:
        """Section lengths, (N,) m."""
        return self._L.copy()

    @property
    def mass(self) -> float:
        """Total mass, kg."""
        return float(sum(s.mass for s in self.params.sections))

    # --- kinematics -----------------------------------------------------------------
    def section_tips(self, q: np.ndarray) -> np.ndarray:
        """Tip positions O_i of all sections in frame 0, (..., N, 3) m."""
        return kin.section_tips(q, self._L, self.coordinates)

    def physical_section_tips(self, q: np.ndarray) -> np.ndarray:
        """Tip positions of the physical sections (the last arc of each), (..., P, 3) m;
        equal to :meth:`section_tips` when every section is one arc."""
        return self.section_tips(q)[..., list(self.params.arc_ends), :]

    def tip(self, q: np.ndarray) -> np.ndarray:
        """End-effector (last section tip) position, (..., 3) m."""
        return self.section_tips(q)[..., -1, :]

    def backbone(self, q: np.ndarray, n: int = 50) -> np.ndarray:
        """Backbone points from base to tip, (..., N·n + 1, 3) m; joints appear once."""
        return kin.backbone_points(q, self._L, n, self.coordinates)

    def points(self, q: np.ndarray, section, s) -> np.ndarray:
        """Backbone points at arc lengths ``s`` (m) of sections ``section`` (0-based),
        (..., P, 3) m; ``section`` and ``s`` are scalars or (P,) arrays."""
        sec = np.atleast_1d(np.asarray(section, dtype=np.int64))
        arc = np.atleast_1d(np.asarray(s, dtype=np.float64))
        sec, arc = np.broadcast_arrays(sec, arc)
        if np.any((sec < 0) | (sec >= self.n_sections)):
            raise ValueError(f"section = {sec.tolist()} is invalid: allowed range is "
                             f"0..{self.n_sections - 1}")
        L = self._L[sec]
        if np.any(~np.isfinite(arc) | (arc < 0) | (arc > L * (1 + 1e-12))):
            raise ValueError(f"s = {arc.tolist()} m is invalid: allowed range is [0, l_i]")
        x, _, _ = kin.point_jacobians(q, self._L, sec.copy(), arc.copy(), jacobian=False,
                                       coordinates=self.coordinates)
        return x

    def disk_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Disk centres (..., D, 3) m and orientations (..., D, 3, 3) for all D disks."""
        sec, arc = [], []
        for i, s in enumerate(self.params.sections):
            sec += [i] * s.n_disks
            arc += list(s.disk_positions)
        sec_a, arc_a = np.asarray(sec, np.int64), np.asarray(arc, np.float64)
        x, _, _ = kin.point_jacobians(q, self._L, sec_a, arc_a, jacobian=False,
                                       coordinates=self.coordinates)
        return x, kin.backbone_frames(q, self._L, sec_a, arc_a, self.coordinates)

    # --- cables (hrcr.actuation) -------------------------------------------------------
    @property
    def n_cables(self) -> int:
        """Number of cables C = Σ n_i (all physical sections)."""
        return sum(s.n_cables for s in self.params.physical_sections)

    def cable_arrays(self, routing: str = "through") -> act.CableArrays:
        """The cables as arrays for the compiled kernels (:func:`hrcr.actuation.pack_cables`)."""
        if routing not in self._cables:
            self._cables[routing] = act.pack_cables(self.params, routing, self.coordinates)
        return self._cables[routing]

    def cable_lengths(self, q: np.ndarray, routing: str = "through") -> np.ndarray:
        """Lengths of all C cables, (..., C) m, ordered by section then hole.

        ``l_c = Σ_k l_k − α_k θ_k cos(β_c − Σ_{m≤k} φ_m)`` over the sections k the cable
        spans: 1…i for ``routing="through"`` (a cable ending at section i's tip runs
        through the proximal disks), section i only for ``"paper"`` (eq. 18). β_c is the
        hole angle (:attr:`hrcr.params.RobotParams.hole_angles`). See :mod:`hrcr.actuation`.
        """
        Q, shape = kin.as_batch(q, self.n_q)
        out = act.lengths_batch(Q, self.cable_arrays(routing))
        return out.reshape(shape + out.shape[1:])

    def cable_jacobian(self, q: np.ndarray, routing: str = "through") -> np.ndarray:
        """∂l/∂q of all cables, (..., C, 2N) m/rad (closed form, exact at θ = 0)."""
        Q, shape = kin.as_batch(q, self.n_q)
        out = act.jacobian_batch(Q, self.cable_arrays(routing))
        return out.reshape(shape + out.shape[1:])

    def cable_torque(self, q: np.ndarray, f: np.ndarray, routing: str = "through") -> np.ndarray:
        """Generalised force of cable tensions, τ = −(∂l/∂q)ᵀ f, (..., 2N) N·m.

        q : (..., 2N) rad; f : (..., C) N (tensions, broadcast against q; f ≥ 0 for real
        cables, not enforced here). By virtual work (δW = −Σ f_c δl_c).
        """
        Q, shape = kin.as_batch(q, self.n_q)
        C = self.n_cables
        F = np.asarray(f, dtype=np.float64)
        try:
            F = np.broadcast_to(F, shape + (C,))
        except ValueError:
            raise ValueError(f"f has shape {F.shape}: expected (..., {C})") from None
        F, _ = kin.as_batch(F, C, "f")
        out = act.torque_batch(Q, F, self.cable_arrays(routing))
        return out.reshape(shape + (self.n_q,))

    def section_cable_lengths(self, q: np.ndarray) -> np.ndarray:
        """Per-section cable lengths of eq. 18 (the paper's routing), (..., N, C_max) m.

        ``l_ij = l_i − α_i θ_i cos(offset_j − Σ_{k≤i} φ_k)`` with the relative offsets
        j·2π/n_i (0, 120°, −120° for three cables), as the paper's model (eq. 19) uses
        them; NaN where a section has fewer than C_max cables. In curvature coordinates
        the same length is linear, ``l_ij = l_i − α_i (κx cos offset_j + κy sin offset_j)``.
        """
        Q, shape = kin.as_batch(q, self.n_q)
        A = self.arrays
        if A.coords == 1:
            proj = (Q[:, 0::2, None] * np.cos(A.cab_off)[None]
                    + Q[:, 1::2, None] * np.sin(A.cab_off)[None])
            out = A.length[None, :, None] - A.cab_alpha[None, :, None] * proj
        else:
            th = Q[:, 0::2]
            Phi = np.cumsum(np.fmod(Q[:, 1::2], kin.TWO_PI), axis=1)
            out = A.length[None, :, None] - A.cab_alpha[None, :, None] * th[..., None] * np.cos(
                A.cab_off[None] - Phi[..., None]
            )
        if np.any(A.cab_m == 0):
            out = np.where(A.cab_m[None] == 0, np.nan, out)
        return out.reshape(shape + out.shape[1:])

    def inverse_kinematics(self, tips: np.ndarray, *, tol: float = 1e-9) -> np.ndarray:
        """Geometric IK from the section tips (eq. 7–9): (..., N, 3) m → (..., 2N) rad.

        Returns θ_i ∈ [0, 2π), φ_i ∈ (−π, π] (in curvature coordinates, the κ of those
        angles). Raises ValueError when a tip does not lie on a PCC arc of its section's
        length (reconstruction error above ``tol`` m).
        """
        O = np.asarray(tips, dtype=np.float64)
        if O.ndim < 2 or O.shape[-2:] != (self.n_sections, 3):
            raise ValueError(f"tips has shape {O.shape}: expected (..., {self.n_sections}, 3)")
        q = kin.inverse_kinematics(O, self._L)
        if self.arrays.coords == 1:
            q = kin.to_curvature(q)
        err = np.linalg.norm(self.section_tips(q) - O, axis=-1)
        if np.any(err > tol):
            idx = np.unravel_index(int(np.argmax(err)), err.shape)
            raise ValueError(
                f"tips[{', '.join(map(str, idx))}] = {O[idx].tolist()} is not reachable by a "
                f"constant-curvature section of length {self._L[idx[-1]]:g} m "
                f"(error {err[idx]:.3g} m > tol {tol:g} m)"
            )
        return q

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of the stacked section tips, (..., 3N, 2N) m/rad (eq. 11)."""
        N = self.n_sections
        _, J, _ = kin.point_jacobians(q, self._L, np.arange(N), self._L,
                                      coordinates=self.coordinates)
        return J.reshape(J.shape[:-3] + (3 * N, self.n_q))

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of the end tip, (..., 3, 2N) m/rad."""
        N = self.n_sections
        _, J, _ = kin.point_jacobians(q, self._L, np.array([N - 1]), self._L[-1:],
                                      coordinates=self.coordinates)
        return J[..., 0, :, :]

    def jacobian_dot_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J̇q̇ of the stacked section tips, (..., 3N) m/s² (eq. 13)."""
        N = self.n_sections
        _, _, a = kin.point_jacobians(q, self._L, np.arange(N), self._L, qd,
                                      coordinates=self.coordinates)
        return a.reshape(a.shape[:-2] + (3 * N,))

    def tip_jacobian_dot_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """J̇q̇ of the end tip, (..., 3) m/s²."""
        N = self.n_sections
        _, _, a = kin.point_jacobians(q, self._L, np.array([N - 1]), self._L[-1:], qd,
                                      coordinates=self.coordinates)
        return a[..., 0, :]

    # --- dynamics -------------------------------------------------------------------
    def _terms(self, q, qd=None, want_C=False):
        Q, shape = kin.as_batch(q, self.n_q)
        A = self._arrays_for(Q) if (want_C or self._quadrature) else self.arrays
        QD = np.zeros_like(Q) if qd is None else self._like(qd, shape + (self.n_q,), "qd")
        M, h, G, C, pe = batch_terms(Q, QD, A, want_C)
        return shape, M, h, G, C, pe

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix M(q), (..., 2N, 2N) kg·m²; symmetric positive definite."""
        shape, M, *_ = self._terms(q)
        return M.reshape(shape + M.shape[1:])

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Christoffel-form Coriolis matrix V(q, q̇), (..., 2N, 2N); Ṁ − 2V is skew.

        Evaluated at Gauss–Legendre nodes, as many as |θ_i| needs (see the class notes);
        ValueError for |θ_i| > 8π."""
        shape, _, _, _, C, _ = self._terms(q, qd, want_C=True)
        return C.reshape(shape + C.shape[1:])

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Centrifugal and Coriolis torques V(q, q̇)q̇, (..., 2N) N·m."""
        shape, _, h, *_ = self._terms(q, qd)
        return h.reshape(shape + h.shape[1:])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) = ∂PE/∂q, gravity and elasticity, (..., 2N) N·m."""
        shape, _, _, G, *_ = self._terms(q)
        return G.reshape(shape + G.shape[1:])

    def elastic(self, q: np.ndarray) -> np.ndarray:
        """Elastic part of G (eq. 24), (..., 2N) N·m (k_i θ_i, or k_i κ_i in curvature
        coordinates)."""
        Q, shape = kin.as_batch(q, self.n_q)
        out = np.zeros_like(Q)
        out[:, 0::2] = self.arrays.stiffness * Q[:, 0::2]
        if self.arrays.coords == 1:
            out[:, 1::2] = self.arrays.stiffness * Q[:, 1::2]
        return out.reshape(shape + (self.n_q,))

    def damping_torque(self, qd: np.ndarray) -> np.ndarray:
        """Viscous damping torque D q̇, (..., 2N) N·m."""
        return np.asarray(qd, dtype=np.float64) * self.arrays.damping

    def _like(self, x, full: tuple[int, ...], name: str) -> np.ndarray:
        """x broadcast to ``full`` = (..., 2N), validated, as a (B, 2N) array."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != full:
            try:
                x = np.broadcast_to(x, full)
            except ValueError:
                raise ValueError(f"{name} has shape {x.shape}: expected {full} or a shape "
                                 "that broadcasts to it") from None
        return kin.as_batch(x, self.n_q, name)[0]

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹(τ − V q̇ − G − D q̇) (Cholesky solve), (..., 2N) rad/s²."""
        if q.__class__ is np.ndarray and qd.__class__ is np.ndarray \
                and tau.__class__ is np.ndarray and q.ndim == 1:
            # fast path: one configuration as three (2N,) float64 arrays; other dtypes,
            # layouts or read-only arrays raise TypeError in the compiled call (typed for
            # exactly these) and take the general path
            flat = self.__dict__.get("_flat")
            if flat is None or flat[0] is not self.arrays:  # the model flattened once
                flat = self.__dict__["_flat"] = (self.arrays, None) if self._quadrature \
                    else (self.arrays, *flatten(self.arrays))
            if flat[1] is not None:
                try:
                    qdd = strict_forward_one()(q, qd, tau, flat[1], flat[2])
                except TypeError:
                    pass
                else:
                    if qdd[0] == qdd[0]:  # all NaN if an input was not finite or not (2N,)
                        return qdd
        Q, shape = kin.as_batch(q, self.n_q)
        A = self._arrays_for(Q) if self._quadrature else self.arrays
        full = shape + (self.n_q,)
        QD = self._like(qd, full, "qd")
        TAU = self._like(tau, full, "tau")
        if Q.shape[0] >= PARALLEL_MIN_BATCH and numba.get_num_threads() > 1:
            out, bad = batch_forward_parallel(Q, QD, TAU, A, numba.get_num_threads())
            if bad >= 0:
                raise ValueError(f"mass matrix is not positive definite at batch index {bad}")
            return out.reshape(full)
        return batch_forward(Q, QD, TAU, A).reshape(full)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """τ = M q̈ + V q̇ + G + D q̇, (..., 2N) N·m."""
        shape, M, h, G, _, _ = self._terms(q, qd)
        full = shape + (self.n_q,)
        QDD = self._like(qdd, full, "qdd")
        QD = self._like(qd, full, "qd")
        tau = np.einsum("bij,bj->bi", M, QDD) + h + G + QD * self.arrays.damping
        return tau.reshape(full)

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """½ q̇ᵀ M q̇, (...,) J."""
        shape, M, *_ = self._terms(q)
        QD = self._like(qd, shape + (self.n_q,), "qd")
        return (0.5 * np.einsum("bi,bij,bj->b", QD, M, QD)).reshape(shape)

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational (eq. 22–23) plus elastic (eq. 24) potential energy, (...,) J."""
        shape, *_, pe = self._terms(q)
        return pe.reshape(shape)

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Total mechanical energy KE + PE, (...,) J."""
        return self.kinetic_energy(q, qd) + self.potential_energy(q)
