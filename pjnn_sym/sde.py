"""Stage 'sde' — the Euler–Maruyama stepper of the stochastic robot (Itô form of (1), (5)).

The robot with generalised-force noise is the Itô SDE

    dq = q̇ dt,     M(q) dq̇ = (τ - C(q, q̇) q̇ - g(q)) dt + Σ dW,

``τ = [τ_a; 0]``, ``Σ = diag(noise)`` (one diffusion gain per joint) and
``dW ~ N(0, dt I)`` an input, so a path is reproducible from its increments. One step is

    q_{k+1} = q_k + dt q̇_k,
    q̇_{k+1} = q̇_k + M(q_k)⁻¹ [dt (τ - C q̇_k - g) + Σ ΔW_k]
             = q̇_k + dt q̈(q_k, q̇_k, τ + Σ ΔW_k / dt),

one forward-dynamics evaluation with the noise as a generalised force (no inverse; the
articulated-body algorithm or an ``LDLᵀ`` solve, whichever is cheaper, :func:`~pjnn_sym.aba.forward_dynamics`).

The diffusion ``[0; M(q)⁻¹ Σ]`` depends on ``q`` only and acts on ``q̇`` only, so the Milstein
correction ``Σ_j (∂b/∂x) b_j`` vanishes (``∂b/∂q̇ = 0`` and ``b`` has no ``q`` rows): here
Euler–Maruyama is the Milstein scheme, of strong order 1 (measured in the tests).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import validate
from .aba import forward_dynamics
from .dynamics import Dynamics, ParametricDynamics, spd_solve


def plant_step(dynamics: Dynamics, dt: float, noise, name: str = "plant_step") -> ca.Function:
    """``(x, tau_a, dW) -> x_next``, one Euler–Maruyama step of ``dt`` (s).

    Parameters
    ----------
    noise : (n,) array
        Diffusion gains ``Σ = diag(noise)`` (N/√s, N·m/√s).
    """
    d = dynamics
    n = d.n
    dt = validate.check_positive("dt", dt, "s")
    noise = validate.check_array("noise", noise, (n,))
    x = ca.SX.sym("x", 2 * n)
    tau_a = ca.SX.sym("tau_a", n - 1)
    dW = ca.SX.sym("dW", n)
    q, dq = x[:n], x[n:]
    force = ca.vertcat(tau_a, 0) + ca.DM(np.diag(noise / dt)) @ dW  # τ + Σ ΔW / dt
    ddq, _ = forward_dynamics(d, q, dq, force)
    x_next = ca.vertcat(q + dt * dq, dq + dt * ddq)
    return ca.Function(name, [x, tau_a, dW], [x_next], ["x", "tau_a", "dW"], ["x_next"])


FRICTION_SPEED = 1e-3  # m/s or rad/s: Coulomb friction is τ_c tanh(q̇ / this) (smooth at rest)


def rig_names(robot) -> tuple[str, ...]:
    """Names of the rig part of the parametric plant's ``p``, after the physical parameters:
    per joint ``<joint>.viscous`` (N·s/m or N·m·s/rad), then per joint ``<joint>.coulomb``
    (N or N·m), then ``step_scale`` (the period's length in units of dt: 1, or a jittered
    period)."""
    return tuple(f"{j}.viscous" for j in robot.joint_names) \
        + tuple(f"{j}.coulomb" for j in robot.joint_names) + ("step_scale",)


def rig_vector(viscous, coulomb, step_scale: float = 1.0) -> np.ndarray:
    """The rig part of ``p`` (:func:`rig_names`)."""
    return np.concatenate([np.asarray(viscous, dtype=float), np.asarray(coulomb, dtype=float),
                           [float(step_scale)]])


def parametric_plant_step(dynamics: ParametricDynamics, dt: float, noise,
                          name: str = "plant_step_p") -> ca.Function:
    """``(x, tau_a, dW, p) -> x_next``: the step of :func:`plant_step` for the robot whose
    physical parameters are ``p[:13 n]`` (:func:`~pjnn_sym.dynamics.parameter_names`), by an
    ``LDLᵀ`` solve of ``M(q, p)``, on a rig with the joint friction and period of ``p[13 n:]``
    (:func:`rig_names`):

        M dq̇ = (τ - b q̇ - τ_c tanh(q̇ / v_s) - C q̇ - g) h + Σ ΔW,   h = s dt,

    ``b`` viscous and ``τ_c`` Coulomb friction per joint, ``v_s`` = :data:`FRICTION_SPEED`,
    ``s`` the step scale (``ΔW ~ N(0, h I)``). At zero friction and ``s = 1`` it equals
    :func:`plant_step` of that robot's :func:`derive` to rounding.

    Parameters
    ----------
    noise : (n,) array
        Diffusion gains ``Σ = diag(noise)`` (N/√s, N·m/√s).
    """
    d = dynamics
    n = d.n
    dt = validate.check_positive("dt", dt, "s")
    noise = validate.check_array("noise", noise, (n,))
    x = ca.SX.sym("x", 2 * n)
    tau_a = ca.SX.sym("tau_a", n - 1)
    dW = ca.SX.sym("dW", n)
    rig = ca.SX.sym("rig", 2 * n + 1)
    viscous, coulomb, scale = rig[:n], rig[n:2 * n], rig[2 * n]
    parts = ca.Function("parts", [d.q, d.dq, d.p], [d.M, d.C, d.g])
    q, dq = x[:n], x[n:]
    M, C, g = parts(q, dq, d.p)
    h = dt * scale
    friction = viscous * dq + coulomb * ca.tanh(dq / FRICTION_SPEED)
    # τ - friction + Σ ΔW / h (at s = 1 the same operations as plant_step)
    force = ca.vertcat(tau_a, 0) - friction + ca.DM(np.diag(noise / dt)) @ dW / scale
    ddq = spd_solve(M, force - C @ dq - g)  # (5) with M, C, g at the parameters p
    x_next = ca.vertcat(q + h * dq, dq + h * ddq)
    p = ca.vertcat(d.p, rig)
    return ca.Function(name, [x, tau_a, dW, p], [ca.cse(x_next)], ["x", "tau_a", "dW", "p"],
                       ["x_next"])


def brownian_increments(seed: int, steps: int, n: int, dt: float) -> np.ndarray:
    """``dW ~ N(0, dt I)`` for ``steps`` periods, shape ``(steps, n)`` (numpy PCG64, seeded)."""
    return np.random.default_rng(seed).normal(0.0, np.sqrt(dt), (steps, n))
