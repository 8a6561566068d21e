"""Peer controllers for the tracking study, with the controller interface
``step(xc, x, t) -> (xc_next, tau_a)``.

* :func:`model_based` — the ideal model-based controller: (23) with the ideal gains (26)–(27)
  and ``v*`` (46) of a given (true) model, the same reference model and generator as the HONN
  controller (:func:`~pjnn_sym.controller.design_controller` with ``mode="model"``).
* :func:`infinite_horizon_lqr` — the textbook alternative: the robot linearised at the plan's
  start (upright for the cart-pendulum) with the plan's effort there, discretised for the
  controller's period (zero-order hold), an infinite-horizon LQR gain from the DARE (scipy),
  tracking the same nominal plan with its inverse-dynamics feedforward,
  ``τ_a = τ_plan(t) - K (x - x_plan(t))``, clipped to the design's actuator limits. The discrete gain matters on light links, whose
  continuous-time LQR modes are faster than the sampling (5300 1/s on the rail arm's elbow).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.linalg as sla

from . import validate
from .controller import Controller, design_controller, saturate
from .evaluate import buffered
from .ledger import quantized
from .partition import Partition

if TYPE_CHECKING:
    from .dynamics import Dynamics
    from .plan import Plan
    from .stages import Build


def model_based(b: Build, model: Partition) -> Controller:
    """The ideal model-based peer on ``model`` (the true plant's partition), designed like the
    controller of ``b`` (its model and reference stages, its configuration)."""
    return design_controller(b.design, b.mechanics, b.reference, b.design.controller,
                             mode="model", model=model)


@dataclass(frozen=True, eq=False)
class LqrPeer:
    """An infinite-horizon LQR tracking the plan (see module docstring)."""

    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    A: np.ndarray
    B: np.ndarray
    step: ca.Function
    xc0: np.ndarray
    monitor: None = None
    signal_names: tuple = ()


def plan_force(d: Dynamics, plan: Plan) -> np.ndarray:
    """The nominal actuator effort along ``plan`` on the robot ``d``: ``τ_a = (M q̈ + C q̇ + g)_a``
    with ``q̈ = [v, f]``, ``f`` the passive acceleration of (44)."""
    n, n_a = d.n, d.n - 1
    fM, fC, fg = (buffered(d.function(key)) for key in ("M", "C", "g"))
    tau = []
    for k in range(len(plan.t)):
        q = np.concatenate([plan.q_ad[k], [plan.q_b[k]]])
        dq = np.concatenate([plan.dq_ad[k], [plan.dq_b[k]]])
        # C-ordered, as np.array(DM) gives them: the products then round as before
        M, C = (np.ascontiguousarray(f[0].reshape(n, n, order="F")) for f in (fM(q), fC(q, dq)))
        g = fg(q)[0]
        # passive row (10): M_ba v + M_b q̈_b + (C dq + g)_b = 0
        ddq_b = -(M[n_a, :n_a] @ plan.v[k] + C[n_a] @ dq + g[n_a]) / M[n_a, n_a]
        ddq = np.concatenate([plan.v[k], [ddq_b]])
        tau.append((M @ ddq + C @ dq + g)[:n_a])
    return np.array(tau)


def zero_order_hold(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold discretisation of ``ẋ = A x + B u`` over ``dt``.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    dt : float
        Sampling period (s).

    Returns
    -------
    A_d, B_d : arrays
        ``A_d = e^{A dt}``, ``B_d = ∫_0^dt e^{A s} ds B``, from one exponential of
        ``[[A, B], [0, 0]] dt``.
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A * dt, B * dt
    exp = sla.expm(block)
    return exp[:n, :n], exp[:n, n:]


def infinite_horizon_lqr(b: Build, Q, R) -> LqrPeer:
    """Discrete LQR on the nominal robot linearised at the plan's start, tracking the plan.

    Parameters
    ----------
    b : pjnn_sym.stages.Build
        The design whose robot, plan, period ``dt`` and actuator limits the peer shares.
    Q : (2n, 2n) SPD
        State weight on ``x - x_plan``.
    R : (n-1, n-1) SPD
        Effort weight.
    """
    d = b.dynamics
    n = d.n
    Q = validate.check_spd("lqr_peer.Q", Q, 2 * n, semidefinite=True)
    R = validate.check_spd("lqr_peer.R", R, n - 1)
    x = ca.vertcat(d.q, d.dq)
    f = ca.vertcat(d.dq, d.ddq)
    lin = ca.Function("linearisation", [x, d.tau_a], [ca.jacobian(f, x), ca.jacobian(f, d.tau_a)])
    plan = b.plan
    effort = plan_force(d, plan)
    # linearised about the plan's start with its effort (the gravity load of an arm), not τ = 0
    A, B = (np.array(m) for m in lin(np.concatenate([plan.q0, plan.dq0]), effort[0]))
    A_d, B_d = zero_order_hold(A, B, b.design.controller.dt)
    P = sla.solve_discrete_are(A_d, B_d, Q, R)
    K = np.linalg.solve(R + B_d.T @ P @ B_d, B_d.T @ P @ A_d)
    rows = np.column_stack([plan.q_ad, plan.q_b, plan.dq_ad, plan.dq_b, effort])
    table = ca.interpolant("lqr_peer_table", "linear", [plan.t.tolist()],
                           quantized(rows, axis=0).ravel().tolist())
    xc, xs, t = ca.MX.sym("xc", 0), ca.MX.sym("x", 2 * n), ca.MX.sym("t")
    values = table(ca.fmin(ca.fmax(t, float(plan.t[0])), float(plan.t[-1])))
    tau, _ = saturate(values[2 * n:] - ca.DM(K) @ (xs - values[:2 * n]), b.design.limits.effort)
    step = ca.Function("lqr_peer_step", [xc, xs, t], [xc, tau], ["xc", "x", "t"],
                       ["xc_next", "tau_a"])
    return LqrPeer(K, Q, R, A, B, step, np.zeros(0))
