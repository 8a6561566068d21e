"""Recursive (spatial-vector) dynamics in CasADi SX: forward dynamics by the articulated-body
algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, Table 7.1), and an
inverse-dynamics kernel (Table 5.1, polarised in the velocity) from which the generated
``mass_matrix``, ``coriolis`` and ``gravity`` of long chains are computed column by column
(:func:`inverse_dynamics_kernel`, :func:`model_functions`).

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
from .sampling import sample_states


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


def _link_models(robot: Robot, q: ca.SX) -> tuple[list, list, list]:
    """Per link: the transform ``ⁱX_λ(q_i)``, the motion subspace ``S_i`` and the spatial
    inertia ``I_i`` about the link origin."""
    X, S, I = [], [], []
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
        X.append(_transform(rotation.T, origin))
        S.append(subspace)
        I.append(spatial_inertia(link.mass, link.com, link.inertia))
    return X, S, I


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
    X, S, I = _link_models(robot, q)
    v, c, pA = [], [], []
    velocity = ca.SX.zeros(6, 1)
    for i in range(n):
        velocity = X[i] @ velocity + S[i] * dq[i]
        v.append(velocity)
        c.append(_cross_motion(velocity, S[i] * dq[i]))
        pA.append(_cross_force(velocity, I[i] @ velocity))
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
    cache = dynamics._cache
    if "forward_dynamics" not in cache:  # decided once per robot: codegen and plant_step share it
        functions = forward_dynamics_candidates(dynamics)
        method = min(functions, key=lambda key: (functions[key].n_instructions(), key))
        cache["forward_dynamics"] = (functions[method], method)
    function, method = cache["forward_dynamics"]
    return function(q, dq, tau), method


METHODS = {"ldl": "LDL^T solve of the Lagrangian M", "aba": "articulated-body algorithm"}


def inverse_dynamics_kernel(robot: Robot, name: str = "rnea") -> ca.Function:
    """``(q, u, w, a, γ) -> B(q; u, w) + M(q) a + γ g(q)`` by the recursive Newton–Euler
    algorithm (Featherstone 2008, Table 5.1) polarised in the velocity.

    ``B`` is the symmetric bilinear form of the velocity terms, ``B(q; q̇, q̇) = C(q, q̇) q̇``:
    ``B_i(u, w) = Σ_jk Γ_ijk u_j w_k`` with the Christoffel symbols ``Γ_ijk`` of
    :mod:`pjnn_sym.dynamics`, symmetric in ``j, k``. So one kernel gives the whole model,

        C(q, q̇) e_j = B(q; q̇, e_j),   M(q) e_j = kernel(q, 0, 0, e_j, 0),
        g(q) = kernel(q, 0, 0, 0, 1),

    from the recursion over the links, with the spatial velocities ``νᵘ_i``, ``νʷ_i`` of the joint
    rates ``u``, ``w``, the spatial acceleration ``α_i`` (``α_0 = -γ [0; g]``) and force ``f_i``:

        νᵘ_i = X_i νᵘ_λ + S_i u_i,   νʷ_i = X_i νʷ_λ + S_i w_i,
        α_i = X_i α_λ + S_i a_i + ½ (νᵘ_i ×ₘ S_i w_i + νʷ_i ×ₘ S_i u_i),
        f_i = I_i α_i + ½ (νᵘ_i ×* I_i νʷ_i + νʷ_i ×* I_i νᵘ_i),
        τ_i = S_iᵀ f_i,   f_λ += X_iᵀ f_i   (from the tip).

    With ``u = w = q̇`` it is the plain RNEA ``M q̈ + C q̇ + γ g``.
    """
    n = robot.n
    q, u, w, a = (ca.SX.sym(label, n) for label in ("q", "u", "w", "a"))
    gamma = ca.SX.sym("gamma")
    X, S, I = _link_models(robot, q)
    v_u, v_w = ca.SX.zeros(6, 1), ca.SX.zeros(6, 1)
    acceleration = -gamma * ca.vertcat(ca.SX.zeros(3, 1),
                                       _constant(np.array(robot.gravity).reshape(3, 1)))
    force = []
    for i in range(n):
        v_u = X[i] @ v_u + S[i] * u[i]
        v_w = X[i] @ v_w + S[i] * w[i]
        acceleration = (X[i] @ acceleration + S[i] * a[i]
                        + 0.5 * (_cross_motion(v_u, S[i] * w[i]) + _cross_motion(v_w, S[i] * u[i])))
        force.append(I[i] @ acceleration
                     + 0.5 * (_cross_force(v_u, I[i] @ v_w) + _cross_force(v_w, I[i] @ v_u)))
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        tau[i] = ca.dot(S[i], force[i])
        if i > 0:
            force[i - 1] = force[i - 1] + X[i].T @ force[i]
    return ca.Function(name, [q, u, w, a, gamma], [ca.cse(ca.vertcat(*tau))],
                       ["q", "u", "w", "a", "gamma"], ["tau"])


def recursive_model(robot: Robot, name: str, kernel: ca.Function | None = None
                    ) -> dict[str, ca.Function]:
    """``M(q)``, ``C(q, q̇)`` and ``g(q)`` as MX Functions ``<name>_mass_matrix``,
    ``<name>_coriolis``, ``<name>_gravity`` that all call one :func:`inverse_dynamics_kernel`,
    column by column in a loop for ``M`` and ``C``.

    The C holds the kernel once (``O(n)`` operations) instead of the three closed forms
    (``O(n²)`` to ``O(n³)``), at ``n`` kernel calls per matrix when run. ``kernel`` is
    :func:`inverse_dynamics_kernel` of ``robot`` if already built.
    """
    n = robot.n
    if kernel is None:
        kernel = inverse_dynamics_kernel(robot, f"{name}_rnea")
    # q, u and γ are the same for every column; w and a are the column's directions
    columns = kernel.map(f"{name}_rnea_columns", "serial", n, [0, 1, 4], [])
    q, dq = ca.MX.sym("q", n), ca.MX.sym("dq", n)
    unit = ca.DM.eye(n)
    return {
        "mass_matrix": ca.Function(f"{name}_mass_matrix", [q], [columns(q, 0, 0, unit, 0)],
                                   ["q"], ["M"]),
        "coriolis": ca.Function(f"{name}_coriolis", [q, dq], [columns(q, dq, unit, 0, 0)],
                                ["q", "dq"], ["C"]),
        "gravity": ca.Function(f"{name}_gravity", [q], [kernel(q, 0, 0, 0, 1)], ["q"], ["g"]),
    }


MODEL_METHODS = {"closed_form": "closed form from the Lagrangian",
                 "recursive": "recursive Newton-Euler kernel"}
MODEL_CODE = ("auto", *MODEL_METHODS)


def closed_form_model(dynamics, name: str) -> dict[str, ca.Function]:
    """``M``, ``C``, ``g`` of :mod:`pjnn_sym.dynamics` as SX Functions with dense outputs."""
    d = dynamics
    # ca.cse merges the subexpressions that are equal but were built apart (the Coriolis matrix
    # of a planar 8-link chain: 3982 -> 2568 operations)
    return {"mass_matrix": ca.Function(f"{name}_mass_matrix", [d.q], [ca.cse(ca.densify(d.M))],
                                       ["q"], ["M"]),
            "coriolis": ca.Function(f"{name}_coriolis", [d.q, d.dq], [ca.cse(ca.densify(d.C))],
                                    ["q", "dq"], ["C"]),
            "gravity": ca.Function(f"{name}_gravity", [d.q], [ca.cse(ca.densify(d.g))],
                                   ["q"], ["g"])}


def model_functions(dynamics, name: str, method: str = "auto"
                    ) -> tuple[dict[str, ca.Function], str]:
    """``<name>_mass_matrix``, ``<name>_coriolis``, ``<name>_gravity`` and the method used.

    ``"closed_form"`` generates the Lagrangian's ``M``, ``C``, ``g`` as straight-line code
    (fewest operations when run); ``"recursive"`` generates the one
    :func:`inverse_dynamics_kernel` they all call (:func:`recursive_model`: ``O(n)`` code, so
    for long chains less C, compile time and flash, at ``n`` kernel calls per matrix; for small
    robots its C is larger). ``"auto"`` takes the recursion when its kernel has at most half the
    SX instructions of the three closed forms together: planar chains from 5 links (8 links:
    646 against 3446), not the shipped designs (the rail arm: 277 against 370). These functions
    are for inspection and verification; the real-time functions (``forward_dynamics``,
    ``controller_step``, ``plant_step``) do not call them.
    """
    if method not in MODEL_CODE:
        raise ValueError(f"method {method!r}: expected one of {MODEL_CODE}")
    if method == "closed_form":
        return closed_form_model(dynamics, name), method
    kernel = inverse_dynamics_kernel(dynamics.robot, f"{name}_rnea")
    if method == "auto":
        closed = closed_form_model(dynamics, name)
        total = sum(fn.n_instructions() for fn in closed.values())
        if 2 * kernel.n_instructions() > total:
            return closed, "closed_form"
    return recursive_model(dynamics.robot, name, kernel), "recursive"


def model_mismatch(dynamics, functions: dict[str, ca.Function], samples: int = 32,
                   seed: int = 3) -> float:
    """Worst relative difference of ``functions`` (as from :func:`model_functions`) from the
    Lagrangian ``M``, ``C``, ``g`` of ``dynamics`` at seeded states (each matrix relative to
    its largest entry over the states)."""
    d = dynamics
    closed = ca.Function("closed", [d.q, d.dq], [d.M, d.C, d.g])
    qs, dqs = sample_states(d.robot, samples, seed)
    theirs = [np.array(v) for v in closed.map(samples)(qs.T, dqs.T)]
    ours = [np.array(functions["mass_matrix"].map(samples)(qs.T)),
            np.array(functions["coriolis"].map(samples)(qs.T, dqs.T)),
            np.array(functions["gravity"].map(samples)(qs.T))]
    return max(float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))
               for a, b in zip(ours, theirs))
