"""Forward dynamics by the articulated-body algorithm (Featherstone, *Rigid Body Dynamics
Algorithms*, 2008, Table 7.1), symbolically in CasADi SX.

The same robot as :mod:`pjnn_sym.dynamics` (frame conventions of :mod:`pjnn_sym.robot`): for
link ``i`` with parent frame ``λ``, the joint frame is placed by ``origin_xyz`` and the rotation
``R_p = rpy(origin_rpy)``; a revolute joint then turns by ``R_j = rot(axis, q_i)``, a prismatic
one translates by ``axis q_i``. Spatial motion vectors are ``[ω; v]`` in body coordinates, and
``ⁱX_λ = [[E, 0], [-E r×, E]]`` with ``E = (R_p R_j)ᵀ`` and ``r`` the link origin in ``λ``.

The three passes are

1. ``v_i = X_i v_λ + S_i q̇_i``, ``c_i = v_i ×ₘ S_i q̇_i``, ``p_i = v_i ×* I_i v_i``;
2. from the tip: ``U_i = I^A_i S_i``, ``D_i = S_iᵀ U_i``, ``u_i = τ_i - S_iᵀ p^A_i``;
   ``I^a = I^A_i - U_i U_iᵀ / D_i``, ``p^a = p^A_i + I^a c_i + U_i u_i / D_i``;
   ``I^A_λ += X_iᵀ I^a X_i``, ``p^A_λ += X_iᵀ p^a``;
3. from the base (``a_0 = -[0; g]``): ``a'_i = X_i a_λ + c_i``,
   ``q̈_i = (u_i - U_iᵀ a'_i) / D_i``, ``a_i = a'_i + S_i q̈_i``,

``O(n)`` operations against ``O(n³)`` for ``M⁻¹`` by ``LDLᵀ``; CasADi's SX drops the
structural zeros (a planar chain never touches its out-of-plane entries) and the dead code.
Every joint takes a generalised force, the passive one too (the stepper's noise enters there).
The result is checked against the Lagrangian ``M q̈ + C q̇ + g = τ`` in the tests.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .dynamics import _constant, axis_angle_rotation, rpy_matrix
from .robot import Robot


def _skew(v) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def _cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """``v ×ₘ m`` for spatial motion vectors ``[ω; v]``."""
    w, u = v[:3], v[3:]
    return ca.vertcat(ca.cross(w, m[:3]), ca.cross(w, m[3:]) + ca.cross(u, m[:3]))


def _cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """``v ×* f`` for a motion vector ``v`` and a force vector ``f = [n; f]``."""
    w, u = v[:3], v[3:]
    return ca.vertcat(ca.cross(w, f[:3]) + ca.cross(u, f[3:]), ca.cross(w, f[3:]))


def spatial_inertia(mass: float, com, inertia) -> ca.SX:
    """``I = [[I_c + m c× c×ᵀ, m c×], [m c×ᵀ, m 1]]`` about the link origin (constant)."""
    c = np.asarray(com, dtype=float)
    cx = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    top = np.asarray(inertia, dtype=float) + mass * cx @ cx.T
    block = np.block([[top, mass * cx], [mass * cx.T, mass * np.eye(3)]])
    return _constant(block)


def _transform(E: ca.SX, r: ca.SX) -> ca.SX:
    """``X = [[E, 0], [-E r×, E]]`` (motion vectors from the parent's to the child's frame)."""
    return ca.vertcat(ca.horzcat(E, ca.SX.zeros(3, 3)), ca.horzcat(-E @ _skew(r), E))


def articulated_body(robot: Robot, q: ca.SX, dq: ca.SX, tau: ca.SX) -> ca.SX:
    """``q̈ = M(q)⁻¹ (τ - C(q, q̇) q̇ - g(q))`` by the articulated-body algorithm.

    Parameters
    ----------
    q, dq : SX (n×1)
        Joint coordinates and velocities.
    tau : SX (n×1)
        Generalised force at every joint (the passive joint's entry included).
    """
    n = robot.n
    X, S, I, v, c, pA = [], [], [], [], [], []
    velocity = ca.SX.zeros(6, 1)
    for i, link in enumerate(robot.links):
        placement = rpy_matrix(link.origin_rpy)
        axis = np.array(link.axis)
        xyz = _constant(np.array(link.origin_xyz).reshape(3, 1))
        if link.is_revolute:
            rotation = _constant(placement) @ axis_angle_rotation(axis, q[i])
            origin = xyz
            subspace = ca.vertcat(_constant(axis.reshape(3, 1)), ca.SX.zeros(3, 1))
        else:
            rotation = _constant(placement)
            origin = xyz + _constant((placement @ axis).reshape(3, 1)) * q[i]
            subspace = ca.vertcat(ca.SX.zeros(3, 1), _constant(axis.reshape(3, 1)))
        Xi = _transform(rotation.T, origin)
        velocity = Xi @ velocity + subspace * dq[i]
        Ii = spatial_inertia(link.mass, link.com, link.inertia)
        X.append(Xi)
        S.append(subspace)
        I.append(Ii)
        v.append(velocity)
        c.append(_cross_motion(velocity, subspace * dq[i]))
        pA.append(_cross_force(velocity, Ii @ velocity))
    IA = list(I)
    U, D, u = [None] * n, [None] * n, [None] * n
    for i in range(n - 1, -1, -1):
        U[i] = IA[i] @ S[i]
        D[i] = ca.dot(S[i], U[i])
        u[i] = tau[i] - ca.dot(S[i], pA[i])
        if i > 0:
            Ia = IA[i] - U[i] @ U[i].T / D[i]
            pa = pA[i] + Ia @ c[i] + U[i] * (u[i] / D[i])
            IA[i - 1] = IA[i - 1] + X[i].T @ Ia @ X[i]
            pA[i - 1] = pA[i - 1] + X[i].T @ pa
    acceleration = ca.vertcat(ca.SX.zeros(3, 1), -_constant(np.array(robot.gravity).reshape(3, 1)))
    ddq = []
    for i in range(n):
        a_prime = X[i] @ acceleration + c[i]
        ddq_i = (u[i] - ca.dot(U[i], a_prime)) / D[i]
        acceleration = a_prime + S[i] * ddq_i
        ddq.append(ddq_i)
    return ca.vertcat(*ddq)


def forward_dynamics_candidates(dynamics) -> dict[str, ca.Function]:
    """``(q, dq, tau) -> q̈`` by each method: ``"ldl"`` (``LDLᵀ`` of the Lagrangian ``M``) and
    ``"aba"`` (:func:`articulated_body`), ``tau`` for every joint."""
    from .dynamics import spd_solve

    n = dynamics.n
    qs, dqs, taus = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
    subs = ca.Function("parts", [dynamics.q, dynamics.dq], [dynamics.M, dynamics.C, dynamics.g])
    M, C, g = subs(qs, dqs)
    candidates = {"ldl": spd_solve(M, taus - C @ dqs - g),
                  "aba": articulated_body(dynamics.robot, qs, dqs, taus)}
    return {key: ca.Function(f"ddq_{key}", [qs, dqs, taus], [expr], ["q", "dq", "tau"], ["ddq"])
            for key, expr in candidates.items()}


def forward_dynamics(dynamics, q: ca.SX, dq: ca.SX, tau: ca.SX) -> tuple[ca.SX, str]:
    """``q̈(q, q̇, τ)`` (``τ`` for every joint) by whichever of the articulated-body algorithm and
    ``LDLᵀ`` of the Lagrangian ``M`` takes fewer operations, and the method's name.

    Small chains favour ``LDLᵀ`` (the cart-pendulum: 27 operations against 61), longer ones the
    recursion (a planar 8-link chain: 976 against 4918). Both give ``M⁻¹ (τ - C q̇ - g)``; the
    tests check one against the other.
    """
    functions = forward_dynamics_candidates(dynamics)
    method = min(functions, key=lambda key: (functions[key].n_instructions(), key))
    return functions[method](q, dq, tau), method


METHODS = {"ldl": "LDL^T solve of the Lagrangian M", "aba": "articulated-body algorithm"}
