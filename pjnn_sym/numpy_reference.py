"""An independent numpy implementation of one period of the cart-pendulum's HONN controller.

Written from the paper and its corrections (docs/method.md), not from
:mod:`pjnn_sym.controller`, and it imports nothing of it: an error in the CasADi controller is
not copied here, so the two disagree when either is wrong. It is the reference of
tests/test_controller.py (:func:`reference_step`) and the numpy controller of the benchmarks'
peers (:class:`NumpyController`: the numpy closed loop of benchmarks/run.py and the check of the
batch peer of benchmarks/numpy_batch.py). It lives in the package so that the tests and the
benchmarks import it like any other module.

Only the cart-pendulum (``n = 2``: one actuated cart, one passive pole) is written out.
"""

from __future__ import annotations

import math

import numpy as np

from pjnn_sym.ledger import rounded
from pjnn_sym.stages import Build


def _rows(b: Build) -> np.ndarray:
    """The rows ``K_d, C_d, F_η, q_ad, q̇_ad, v`` of the LQR and plan tables as the generated C
    holds them: the build's recorded ``reference.table`` (:mod:`pjnn_sym.ledger`)."""
    return np.asarray(b.numbers["reference.table"])


def _phase(b: Build, t: float) -> tuple[float, float | None]:
    """``(t_eff, τ)``: the time the target is read at, and the phase in the periodic table past
    the switch time (None before it, or for a held continuation), with math.fmod."""
    cont = b.reference.continuation
    if t <= cont.t_switch:
        return t, None
    if cont.kind == "hold":
        return cont.t_switch, None
    tau = math.fmod(t - cont.t_switch, cont.period)
    return cont.t_switch + tau, tau


def _table(b: Build, t):
    """K_d, C_d, F_η and the plan at t, by numpy interpolation of the (rounded) tables: the
    finite-horizon rows up to the switch time, the recorded periodic rows past it."""
    lqr = b.lqr
    t_eff, tau = _phase(b, t)
    if tau is not None:
        rows = np.asarray(b.numbers["reference.continuation"])
        grid = np.linspace(0.0, b.reference.continuation.period, rows.shape[0])
        return [np.interp(tau, grid, rows[:, j]) for j in range(rows.shape[1])]
    tc = min(max(t_eff, lqr.t[0]), lqr.t[-1])
    rows = _rows(b)
    return [np.interp(tc, lqr.t, rows[:, j]) for j in range(rows.shape[1])]


class NumpyController:
    """``step(xc, x, t) -> (xc_next, tau)`` for a cart-pendulum build ``b`` (n = 2).

    The tables are rounded and stacked once, so a step costs what a numpy user's loop would.

    Parameters
    ----------
    b : pjnn_sym.pipeline.Build
        A cart-pendulum build.
    target : callable, optional
        ``target(t) -> (q_bd, dq_bd, ddq_bd)`` (floats); defaults to the design's CasADi target
        function.
    """

    def __init__(self, b: Build, target=None):
        self.b, self.c = b, b.controller
        fn = b.design.reference.target.function()
        self.target = target or (lambda t: tuple(float(v) for v in fn(t)))
        self.grid = b.lqr.t
        self.rows = _rows(b)
        self.t_switch = b.reference.continuation.t_switch

    def step(self, xc, x, t):
        if t > self.t_switch:
            return _reference_step(self.b, self.c, xc, x, t, self.target(_phase(self.b, t)[0]),
                                   _table(self.b, t))
        return _reference_step(self.b, self.c, xc, x, t, self.target(t),
                               [np.interp(max(t, self.grid[0]), self.grid, self.rows[:, j])
                                for j in range(6)])


def reference_step(b: Build, c, xc, x, t):
    """One period at ``(xc, x, t)`` with the design's target and tables.

    Parameters
    ----------
    b : pjnn_sym.pipeline.Build
        A cart-pendulum build (its design, plan and LQR tables).
    c : pjnn_sym.controller.Controller
        The controller whose configuration, layout and gains are used (``b.controller`` or
        one designed with other options on the same build); only its data are read.
    xc : (nxc,) array
        The controller's state.
    x : (4,) array
        ``[q_cart, q_pole, dq_cart, dq_pole]``.
    t : float
        Time (s).

    Returns
    -------
    xc_next : (nxc,) array
    tau : float
        The cart's force (N), after the effort clip.
    """
    fn = b.design.reference.target.function()
    return _reference_step(b, c, xc, x, t, tuple(float(v) for v in fn(_phase(b, t)[0])),
                           _table(b, t))


def _rail_lean(b: Build, rail: dict, g: float, lam: float, pos: float, vel: float) -> float:
    """The cart's lean within the rail supervisor's bounds (docs/rail.md): braked with the
    largest lean after a reaction ``T``, at ``g λ_max`` less the plan's largest acceleration,
    the cart at ``pos`` moving at ``vel`` (its predicted velocity) must stop inside the rail
    less the margin; with less than the band of room toward an end, the lean toward it is
    bounded by ``λ_max (1 - 2 (1 - room/band))``, a full brake at no room."""
    # the cart: a lean of +λ accelerates it toward +x (per_lean = g > 0)
    lo, hi = b.design.limits.position[0]
    lo, hi = lo + rail["margin"], hi - rail["margin"]
    # a lean λ accelerates the cart by λ / lean_gain (= g λ), as the controller stores lean_gain
    brake = float(rounded(np.array([rail["max_lean"] / float(rounded(1.0 / g))
                                    - np.max(np.abs(b.plan.v[:, 0]))]))[0])
    T, band, top = rail["reaction"], rail["band"], rail["max_lean"]
    ahead, back = max(vel, 0.0), max(-vel, 0.0)
    room_hi = hi - pos - vel * T - ahead ** 2 / (2.0 * brake)
    room_lo = pos - lo + vel * T - back ** 2 / (2.0 * brake)
    upper = top * (1.0 - 2.0 * min(max(1.0 - room_hi / band, 0.0), 1.0))
    lower = -top * (1.0 - 2.0 * min(max(1.0 - room_lo / band, 0.0), 1.0))
    return float(min(max(lam, lower, -top), upper, top))


def _reference_step(b: Build, c, xc, x, t, targets, table):
    """One period of the HONN controller of the cart-pendulum (n = 2), written from the paper."""
    cfg = c.config
    target = b.design.reference.target
    q_bd, dq_bd, ddq_bd = targets
    Kd, Cd, F_eta, q_p, dq_p, v_p = table
    Md = float(b.design.reference.weights.M_d[0, 0])
    if cfg.outer_loop is not None:
        # the outer loop's lean: a pole leaning λ holds the cart at ẍ = g λ (the pole's row at
        # rest, m l cos θ ẍ = m g l sin θ at θ = 0), so λ = a / g for the cart's acceleration a
        o, g = cfg.outer_loop, float(np.linalg.norm(b.design.robot.gravity))
        dv = x[2] - dq_p
        # the closed forms, stored as the generated controller stores its gains (10 digits)
        if o["predict"]:
            # the cart's velocity change while the pole settles from (δθ, δθ̇) under (45):
            # ẍ = g θ - (4l/3) θ̈ for the uniform rod, integrated, with ∫θ = (k2 δθ + δθ̇)/k1
            pole = b.design.robot.links[-1]
            half = float(np.linalg.norm(pole.com))
            k1, k2 = target.k1, target.k2
            V = rounded(np.array([g * k2 / k1, 4.0 * half / 3.0 + g / k1]))
            dv += V[0] * (x[1] - q_bd) + V[1] * (x[3] - dq_bd)
        a = -o["omega"] ** 2 * (x[0] - q_p) - 2.0 * o["zeta"] * o["omega"] * dv
        lean = float(rounded(1.0 / g))
        lam = float(np.clip(lean * a, -o["max_lean"], o["max_lean"]))
        if o["rail"] is not None:
            lam = _rail_lean(b, o["rail"], g, lam, x[0], dq_p + dv)
        q_bd = q_bd + lam
    blk = {blk.name: xc[blk.offset:blk.offset + blk.length] for blk in c.layout}
    l, l_v = c.basis.size, c.basis_v.size
    state = dict(q_cart=x[0], q_pole=x[1], dq_cart=x[2], dq_pole=x[3])
    S = c.basis.expression(np.array([[state[k]] for k in c.basis.inputs]))[:, 0]
    zvals = dict(q_bd=q_bd, dq_bd=dq_bd, ddq_bd=ddq_bd, q_pole=x[1], dq_pole=x[3],
                 q_ad_cart=blk["q_ad"][0], dq_ad_cart=blk["dq_ad"][0])
    S_v = c.basis_v.expression(np.array([[zvals[k]] for k in c.basis_v.inputs]))[:, 0]
    W = {k: blk[f"W_{k}"].reshape(-1, l) for k in "KLTG"}  # rows: gain entries (row-major)
    K_hat, L_hat, T_hat, G_hat = W["K"] @ S, W["L"] @ S, W["T"] @ S, W["G"] @ S
    v_hat = float(blk["W_v"] @ S_v)  # (47), n-1 = 1
    if b.design.limits.effort is not None and cfg.accel_limit == "auto":
        # what the cart's actuator gives the cart carrying the pole: τ_max / (M + m)
        a_max = b.design.limits.effort[0] / sum(link.mass for link in b.design.robot.links)
        v_hat = float(np.clip(v_hat, -a_max, a_max))
    r_m = -F_eta + Kd * (blk["q_ad"][0] - q_p) + Cd * (blk["dq_ad"][0] - dq_p) \
        + Md * (v_hat - v_p)  # docs/method.md: online reference model
    qbar_a, qbar_b = np.array([x[0], x[2]]), np.array([x[1], x[3]])
    e = qbar_a - np.array([blk["q_m"][0], blk["dq_m"][0]])  # (33)
    rho = e @ c.P_m @ e
    b_ = (c.P_m @ e)[1]
    sat = np.sign(b_) if cfg.robust == "sgn" else np.clip(b_ / cfg.boundary, -1, 1)
    tau_r = -(cfg.k_r * rho + c.k3 * (np.linalg.norm(c.P_m, 2) * np.linalg.norm(e)) ** 2) * sat \
        - cfg.k2 * b_  # (37), corrected
    if cfg.regressors == "deviation":  # K̂ [q_a - q_m; q̇_a] + T̂ (r_m - K_d q_m)
        mult_K, mult_T = np.array([x[0] - blk["q_m"][0], x[2]]), r_m - Kd * blk["q_m"][0]
    else:  # the paper's (32): K̂ q̄_a + T̂ r_m
        mult_K, mult_T = qbar_a, r_m
    tau = float(K_hat @ mult_K + L_hat @ qbar_b + (T_hat * mult_T)[0] + G_hat[0] + tau_r)  # (32)
    limit = b.design.limits.effort
    integrate = 1.0  # anti-windup: the laws hold while the actuator saturates
    if limit is not None and abs(tau) > limit[0]:
        tau, integrate = float(np.clip(tau, -limit[0], limit[0])), 0.0
    dt = cfg.dt * integrate  # the weights' period (the models below use cfg.dt)
    W0 = {k: c.xc0[c.block(f"W_{k}").offset:][:c.block(f"W_{k}").length].reshape(-1, l)
          for k in "KLTG"}
    nxt = {}

    def radius(key):  # the build's recorded radius, for the build's own controller
        return b.numbers.get(f"controller.radius.{key}") if c is b.controller else None

    for k, mult in (("K", mult_K), ("L", qbar_b), ("T", np.array([mult_T])),
                    ("G", np.ones(1))):
        cubic = rho if cfg.law == "paper" else 1.0  # law "gradient": without eᵀ P_m e
        law = -cfg.gamma[k] * np.outer(b_ * mult * cubic, S)  # (36), W_G without q̄_b (docs/method.md)
        nxt[k] = _projected(W[k] + dt * (law - cfg.sigma * cfg.gamma[k] * (W[k] - W0[k])), W0[k],
                            cfg, radius(f"W_{k}"))
    phi_t = np.array([x[1] - blk["q_bm"][0], x[3] - blk["dq_bm"][0]])
    W0_v = c.xc0[c.block("W_v").offset:][:l_v]
    W_v = _projected(blk["W_v"] + dt * (cfg.gamma["v"] * S_v * (phi_t @ c.P_W[:, 1])
                                        * c.coupling_sign[0]
                                        - cfg.sigma_v * cfg.gamma["v"] * (blk["W_v"] - W0_v)),
                     W0_v, cfg, radius("W_v"))  # (50)
    dt = cfg.dt
    ddq_m = (-Kd * blk["q_m"][0] - Cd * blk["dq_m"][0] + r_m) / Md  # (13)
    f_m = -target.k1 * (blk["q_bm"][0] - q_bd) - target.k2 * (blk["dq_bm"][0] - dq_bd) + ddq_bd

    def hold(p, v, a):
        return p + dt * v + 0.5 * dt * dt * a, v + dt * a

    q_m, dq_m = hold(blk["q_m"][0], blk["dq_m"][0], ddq_m)
    q_ad, dq_ad = hold(blk["q_ad"][0], blk["dq_ad"][0], v_hat)
    q_bm, dq_bm = hold(blk["q_bm"][0], blk["dq_bm"][0], f_m)
    xc_next = np.concatenate([[q_m, dq_m, q_ad, dq_ad, q_bm, dq_bm]]
                             + [nxt[k].ravel() for k in "KLTG"] + [W_v])
    return xc_next, tau


def _projected(W, W0, cfg, stored=None):
    """The radial projection onto ‖W - W0‖ <= radius · max(‖W0‖, radius_floor) (``stored``:
    the radius the build recorded, else computed and stored to 10 digits as the C stores it)."""
    R = float(np.asarray(stored)) if stored is not None else \
        float(rounded(cfg.radius * max(np.linalg.norm(W0), cfg.radius_floor)))
    offset = W - W0
    return W0 + offset * min(1.0, R / max(np.linalg.norm(offset), R))
