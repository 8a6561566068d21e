"""Peer controllers for the tracking study, with the controller interface
``step(xc, x, t) -> (xc_next, tau_a)``.

* :func:`model_based` — the ideal model-based controller: (23) with the ideal gains (26)–(27)
  and ``v*`` (46) of a given (true) model, the same reference model and generator as the HONN
  controller (:func:`~pjnn_sym.controller.design_controller` with ``mode="model"``).
* :func:`infinite_horizon_lqr` — the textbook alternative: the robot linearised at the plan's
  start (upright for the cart-pendulum) with the plan's effort there, discretised for the
  controller's period (zero-order hold), an infinite-horizon LQR gain from the DARE (scipy),
  tracking the same nominal plan with its inverse-dynamics feedforward,
  ``τ_a = τ_plan(t) - K (x - x_plan(t) - [r; 0; ṙ; 0])``, clipped to the design's actuator
  limits. The discrete gain matters on light links, whose continuous-time LQR modes are faster
  than the sampling (5300 1/s on the rail arm's elbow). It starts as the HONN controller does
  (bumpless): the offset ``r`` of the actuated joints' reference starts at the measured
  departure from the plan, ``r(0) = q_a - q_a,plan``, ``ṙ(0) = q̇_a - q̇_a,plan``, and returns
  to zero as a critically damped pair, ``r̈ = -ω² r - 2ω ṙ`` (ω: the design's outer-loop
  rate, else :data:`BUMPLESS_OMEGA`), advanced exactly over each period; without it the peer
  began the cart-pendulum with a 1.014 m/s velocity error. Past the switch time the plan it
  tracks continues as the HONN controller's does (:func:`pjnn_sym.continuation.closed_window`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.linalg as sla

from . import validate
from .continuation import closed_window, continued_table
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


BUMPLESS_OMEGA = 1.3  # 1/s: the return of the LQR peer's reference offset without an outer loop


@dataclass(frozen=True, eq=False)
class LqrPeer:
    """An infinite-horizon LQR tracking the plan (see module docstring); its state ``xc`` is the
    reference offset ``[r; ṙ]`` of the actuated joints."""

    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    A: np.ndarray
    B: np.ndarray
    step: ca.Function
    xc0: np.ndarray
    plan_start: np.ndarray  # x_plan(t0)
    omega: float
    monitor: None = None
    signal_names: tuple = ()

    def start_state(self, x: np.ndarray) -> np.ndarray:
        """The offset ``[r; ṙ]`` at the first measurement ``x``: the actuated joints' departure
        from the plan's start (a bumpless start)."""
        n = self.plan_start.size // 2
        x = validate.check_array("x", x, (2 * n,))
        deviation = x - self.plan_start
        return np.concatenate([deviation[:n - 1], deviation[n:2 * n - 1]])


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
    rows = quantized(np.column_stack([plan.q_ad, plan.q_b, plan.dq_ad, plan.dq_b, effort]), axis=0)
    cont = b.reference.continuation
    periodic = None
    if cont.kind == "periodic":
        periodic = quantized(closed_window(plan.t, rows, cont.t_switch, cont.period,
                                           cont.tau)[0], axis=0)
    table = continued_table("lqr_peer", plan.t, rows, cont, periodic)
    n_a = n - 1
    outer = b.design.controller.outer_loop
    omega = float(outer["omega"]) if outer is not None else BUMPLESS_OMEGA
    decay = sla.expm(np.array([[0.0, 1.0], [-omega * omega, -2.0 * omega]])
                     * b.design.controller.dt)  # r̈ = -ω² r - 2ω ṙ over one period, exactly
    xc, xs, t = ca.MX.sym("xc", 2 * n_a), ca.MX.sym("x", 2 * n), ca.MX.sym("t")
    values = table(t)
    r, dr = xc[:n_a], xc[n_a:]
    reference = values[:2 * n] + ca.vertcat(r, 0.0, dr, 0.0)
    tau, _ = saturate(values[2 * n:] - ca.DM(K) @ (xs - reference), b.design.limits.effort)
    xc_next = ca.vertcat(decay[0, 0] * r + decay[0, 1] * dr, decay[1, 0] * r + decay[1, 1] * dr)
    step = ca.Function("lqr_peer_step", [xc, xs, t], [xc_next, tau], ["xc", "x", "t"],
                       ["xc_next", "tau_a"])
    return LqrPeer(K, Q, R, A, B, step, np.zeros(2 * n_a),
                   np.concatenate([plan.q0, plan.dq0]), omega)
