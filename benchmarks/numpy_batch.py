"""The numpy batch peer of a campaign: the cart-pendulum's closed loop over a block of paths.

The peer of the compiled closed loop of a campaign (benchmarks/campaign.py and
:mod:`pjnn_sym.campaign`): every path of the block one row of a numpy array, written as a numpy
user would write it (array operations and ``einsum`` across the paths, a Python loop over the
time steps only).

The controller is the HONN controller period of :mod:`pjnn_sym.numpy_reference`
(``NumpyController``, written from the paper and its corrections, docs/method.md), the same
mathematics vectorised across paths: the per-step
scalars (the interpolated tables ``K_d, C_d, F_η`` and the plan, the target ``q_bd(t)``) are
computed once per step, everything that depends on a path's state (the outer loop's lean and
its clip, the bases, the robust term, the effort clip and its anti-windup, the weight laws and
their radial projections, the reference models) is computed for all paths at once. The plant is
the Euler–Maruyama step of the closed-form cart-pendulum model (53) of ``cart_numpy_loop`` in
benchmarks/dynamics_peers.py, with the design's noise gains.

Run: ``python benchmarks/numpy_batch.py`` (the check against the scalar reference and the
CasADi controller, then steps/s for 1 to 4096 paths; under a minute). It writes no file;
benchmarks/campaign.py imports :func:`numpy_batch_loop` for its numpy row.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from pjnn_sym.ledger import quantized
from pjnn_sym.numpy_reference import NumpyController
from pjnn_sym.plan import rig_start

TABLE_COLUMNS = 6  # K_d, C_d, F_η, q_ad, dq_ad, v (the plan), as in pjnn_sym/numpy_reference.py
GAIN_BLOCKS = "KLTG"


class BatchNumpyController:
    """One period of the cart-pendulum's HONN controller for ``P`` paths at once.

    ``step(xc, x, t) -> (xc_next, tau)`` with ``xc`` of shape ``(P, nxc)``, ``x`` of shape
    ``(P, 4)`` (``[q_cart, q_pole, dq_cart, dq_pole]`` per path) and one time ``t`` for all
    paths; row ``p`` of the result is ``NumpyController(b).step(xc[p], x[p], t)`` of
    :mod:`pjnn_sym.numpy_reference`.

    Parameters
    ----------
    b : pjnn_sym.pipeline.Build
        A cart-pendulum build (``n = 2``: one actuated joint, the cart, and the passive pole).
    target : callable, optional
        ``target(t) -> (q_bd, dq_bd, ddq_bd)`` (floats); defaults to the design's CasADi target
        function, as in the reference.
    """

    def __init__(self, b, target=None):
        self.b = b
        self.c = c = b.controller
        self.cfg = cfg = c.config
        if c.block("q_m").length != 1:
            raise ValueError("BatchNumpyController is written for the cart-pendulum (n = 2)")
        fn = b.design.reference.target.function()
        self.target = target or (lambda t: tuple(float(v) for v in fn(t)))
        self.passive = b.design.reference.target  # k1, k2 of the passive reference model (45)

        # the tables, rounded as the generated code holds them, and np.interp's slopes
        lqr, plan = b.lqr, b.plan
        self.grid = np.asarray(lqr.t, dtype=float)
        self.rows = quantized(np.column_stack([lqr.K_d[:, 0, 0], lqr.C_d[:, 0, 0],
                                               lqr.F_eta[:, 0], plan.q_ad[:, 0],
                                               plan.dq_ad[:, 0], plan.v[:, 0]]), axis=0)
        self.slopes = np.diff(self.rows, axis=0) / np.diff(self.grid)[:, None]
        self.M_d = float(b.design.reference.weights.M_d[0, 0])

        # constants of the outer loop
        self.gravity = float(np.linalg.norm(b.design.robot.gravity))
        self.pole_half_length = float(np.linalg.norm(b.design.robot.links[-1].com))

        # the effort limit and the generator's acceleration bound τ_max / (M + m)
        limit = b.design.limits.effort
        self.effort_limit = None if limit is None else float(limit[0])
        self.accel_limit = None
        if limit is not None and cfg.accel_limit == "auto":
            self.accel_limit = limit[0] / sum(link.mass for link in b.design.robot.links)

        # the robust term's constant ‖P_m‖₂ and the passive Lyapunov column P_W[:, 1]
        self.P_m = np.asarray(c.P_m, dtype=float)
        self.P_m_norm = float(np.linalg.norm(self.P_m, 2))
        self.P_W_column = np.asarray(c.P_W, dtype=float)[:, 1]
        self.coupling_sign = float(c.coupling_sign[0])

        # the layout of xc, the initial weights W0 and the radii of the projections
        self.l, self.l_v = c.basis.size, c.basis_v.size
        self.nxc = int(c.xc0.size)
        self.offsets = {blk.name: (blk.offset, blk.offset + blk.length) for blk in c.layout}
        self.W0 = {k: self._block(c.xc0[None, :], f"W_{k}").reshape(-1, self.l)
                   for k in GAIN_BLOCKS}  # (rows, l), rows: gain entries (row-major)
        self.W0_v = self._block(c.xc0[None, :], "W_v")[0]
        self.radius = {k: self._radius(W0) for k, W0 in self.W0.items()}
        self.radius_v = self._radius(self.W0_v)

    def _block(self, xc, name):
        """The columns of block ``name`` of the controller states ``xc`` ``(P, nxc)``."""
        start, stop = self.offsets[name]
        return xc[:, start:stop]

    def _radius(self, W0):
        """The projection radius ``radius · max(‖W0‖, radius_floor)`` (one per block)."""
        return self.cfg.radius * max(float(np.linalg.norm(W0)), self.cfg.radius_floor)

    @staticmethod
    def _projected(W, W0, radius):
        """The radial projection of each path's weights ``W`` ``(P, ...)`` onto
        ``‖W - W0‖ <= radius`` (the Frobenius norm of the path's block)."""
        offset = W - W0
        flat = offset.reshape(offset.shape[0], -1)
        norm = np.sqrt(np.einsum("pk,pk->p", flat, flat))
        factor = np.minimum(1.0, radius / np.maximum(norm, radius))
        return W0 + offset * factor.reshape((-1,) + (1,) * (W.ndim - 1))

    def table(self, t):
        """``K_d, C_d, F_η, q_ad, dq_ad, v`` of the plan at ``t`` (clipped to the horizon): the
        linear interpolation of ``np.interp`` (same index, slope and formula), for the six
        columns at once."""
        grid = self.grid
        tc = min(max(t, grid[0]), grid[-1])
        if tc >= grid[-1]:
            return self.rows[-1]
        j = int(np.searchsorted(grid, tc, side="right")) - 1
        if tc == grid[j]:
            return self.rows[j]
        return self.slopes[j] * (tc - grid[j]) + self.rows[j]

    def step(self, xc, x, t):
        """One period for every path.

        Parameters
        ----------
        xc : (P, nxc) array
            The controller states.
        x : (P, 4) array
            The measured states ``[q_cart, q_pole, dq_cart, dq_pole]``.
        t : float
            The time (s), the same for all paths.

        Returns
        -------
        xc_next : (P, nxc) array
        tau : (P,) array
            The cart's force (N), clipped to the effort limit.
        """
        cfg, c, l = self.cfg, self.c, self.l
        paths = x.shape[0]
        q_bd, dq_bd, ddq_bd = self.target(t)
        Kd, Cd, F_eta, q_p, dq_p, v_p = self.table(t)
        q_cart, q_pole, dq_cart, dq_pole = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
        q_m, dq_m = xc[:, self.offsets["q_m"][0]], xc[:, self.offsets["dq_m"][0]]
        q_ad, dq_ad = xc[:, self.offsets["q_ad"][0]], xc[:, self.offsets["dq_ad"][0]]
        q_bm, dq_bm = xc[:, self.offsets["q_bm"][0]], xc[:, self.offsets["dq_bm"][0]]

        # the outer loop's lean λ = clip(a / g, ±max_lean), one per path
        q_bd = np.full(paths, q_bd)
        if cfg.outer_loop is not None:
            o, g = cfg.outer_loop, self.gravity
            dv = dq_cart - dq_p
            if o["predict"]:
                k1, k2 = self.passive.k1, self.passive.k2
                dv = dv + 4.0 * self.pole_half_length / 3.0 * (dq_pole - dq_bd) \
                    + g * (k2 * (q_pole - q_bd) + (dq_pole - dq_bd)) / k1
            a = -o["omega"] ** 2 * (q_cart - q_p) - 2.0 * o["zeta"] * o["omega"] * dv
            q_bd = q_bd + np.clip(a / g, -o["max_lean"], o["max_lean"])

        # the bases, one column per path: S (l, P), S_v (l_v, P)
        state = dict(q_cart=q_cart, q_pole=q_pole, dq_cart=dq_cart, dq_pole=dq_pole)
        S = c.basis.expression(np.stack([state[k] for k in c.basis.inputs]))
        zvals = dict(q_bd=q_bd, dq_bd=np.full(paths, dq_bd), ddq_bd=np.full(paths, ddq_bd),
                     q_pole=q_pole, dq_pole=dq_pole, q_ad_cart=q_ad, dq_ad_cart=dq_ad)
        S_v = c.basis_v.expression(np.stack([zvals[k] for k in c.basis_v.inputs]))
        S, S_v = S.T, S_v.T  # (P, l), (P, l_v)

        # the gains of (32) by the block-wise operator: W (P, rows, l) against S (P, l)
        W = {k: self._block(xc, f"W_{k}").reshape(paths, -1, l) for k in GAIN_BLOCKS}
        K_hat, L_hat, T_hat, G_hat = (np.einsum("pil,pl->pi", W[k], S) for k in GAIN_BLOCKS)
        W_v = self._block(xc, "W_v")
        v_hat = np.einsum("pl,pl->p", W_v, S_v)  # (47), n-1 = 1
        if self.accel_limit is not None:
            v_hat = np.clip(v_hat, -self.accel_limit, self.accel_limit)
        r_m = -F_eta + Kd * (q_ad - q_p) + Cd * (dq_ad - dq_p) \
            + self.M_d * (v_hat - v_p)  # docs/method.md: online reference model

        # the matching error (33) and the robust term (37), corrected
        qbar_a = np.stack([q_cart, dq_cart], axis=1)  # (P, 2)
        qbar_b = np.stack([q_pole, dq_pole], axis=1)
        e = qbar_a - np.stack([q_m, dq_m], axis=1)
        P_e = e @ self.P_m.T  # rows: P_m e
        rho = np.einsum("pi,pi->p", e, P_e)
        b_ = P_e[:, 1]
        sat = np.sign(b_) if cfg.robust == "sgn" else np.clip(b_ / cfg.boundary, -1, 1)
        e_norm = np.sqrt(np.einsum("pi,pi->p", e, e))
        tau_r = -(cfg.k_r * rho + c.k3 * (self.P_m_norm * e_norm) ** 2) * sat - cfg.k2 * b_

        # the force (32) with the design's regressors, clipped with anti-windup
        if cfg.regressors == "deviation":  # K̂ [q_a - q_m; q̇_a] + T̂ (r_m - K_d q_m)
            mult_K = np.stack([q_cart - q_m, dq_cart], axis=1)
            mult_T = r_m - Kd * q_m
        else:  # the paper's (32): K̂ q̄_a + T̂ r_m
            mult_K, mult_T = qbar_a, r_m
        tau = np.einsum("pi,pi->p", K_hat, mult_K) + np.einsum("pi,pi->p", L_hat, qbar_b) \
            + T_hat[:, 0] * mult_T + G_hat[:, 0] + tau_r
        if self.effort_limit is not None:
            saturated = np.abs(tau) > self.effort_limit
            tau = np.where(saturated, np.clip(tau, -self.effort_limit, self.effort_limit), tau)
            integrate = np.where(saturated, 0.0, 1.0)  # the laws hold while it saturates
        else:
            integrate = np.ones(paths)
        dt_w = (cfg.dt * integrate)[:, None, None]  # the weights' period, per path

        # the weight laws (36), W_G without q̄_b (docs/method.md), projected
        cubic = rho if cfg.law == "paper" else np.ones(paths)  # "gradient": without eᵀ P_m e
        mults = dict(K=mult_K, L=qbar_b, T=mult_T[:, None], G=np.ones((paths, 1)))
        xc_next = np.empty((paths, self.nxc))
        for k in GAIN_BLOCKS:
            gamma = cfg.gamma[k]
            scaled = b_[:, None] * mults[k] * cubic[:, None]  # (P, rows)
            law = -gamma * (scaled[:, :, None] * S[:, None, :])  # (P, rows, l)
            leak = cfg.sigma * gamma * (W[k] - self.W0[k])
            W_next = self._projected(W[k] + dt_w * (law - leak), self.W0[k], self.radius[k])
            start, stop = self.offsets[f"W_{k}"]
            xc_next[:, start:stop] = W_next.reshape(paths, -1)

        # the generator's weight law (50), projected
        phi_t = np.stack([q_pole - q_bm, dq_pole - dq_bm], axis=1)
        gamma_v = cfg.gamma["v"]
        drive = gamma_v * S_v * (phi_t @ self.P_W_column)[:, None] * self.coupling_sign
        leak_v = cfg.sigma_v * gamma_v * (W_v - self.W0_v)
        start, stop = self.offsets["W_v"]
        xc_next[:, start:stop] = self._projected(W_v + dt_w[:, :, 0] * (drive - leak_v),
                                                 self.W0_v, self.radius_v)

        # the reference model (13), the generator (44) and the passive reference model (45),
        # held over the period (models at cfg.dt)
        dt = cfg.dt
        ddq_m = (-Kd * q_m - Cd * dq_m + r_m) / self.M_d
        f_m = -self.passive.k1 * (q_bm - q_bd) - self.passive.k2 * (dq_bm - dq_bd) + ddq_bd
        for (pos, vel), (p, v, acc) in ((("q_m", "dq_m"), (q_m, dq_m, ddq_m)),
                                        (("q_ad", "dq_ad"), (q_ad, dq_ad, v_hat)),
                                        (("q_bm", "dq_bm"), (q_bm, dq_bm, f_m))):
            xc_next[:, self.offsets[pos][0]] = p + dt * v + 0.5 * dt * dt * acc
            xc_next[:, self.offsets[vel][0]] = v + dt * acc
        return xc_next, tau


class _CartModel:
    """The constants of the closed-form cart-pendulum model (53) of ``cart_numpy_loop``."""

    def __init__(self, b):
        robot = b.design.robot
        cart, pole = robot.links
        self.m_c, self.m_p, self.l = cart.mass, pole.mass, pole.com[2]
        self.inertia_p = pole.inertia[1][1] + self.m_p * self.l * self.l  # about the pivot y
        self.grav = -robot.gravity[2]
        self.sigma = np.asarray(b.design.controller.noise, dtype=float)
        self.dt = b.design.controller.dt


def batch_plant_step(b, x, tau, dW, model=None):
    """The Euler–Maruyama step of the closed-form cart-pendulum model for every path.

    ``M(θ) Δq̇ = dt (τ e_1 - h(θ, θ̇)) + σ dW``, ``Δq = dt q̇``, as ``cart_numpy_loop`` of
    benchmarks/dynamics_peers.py.

    Parameters
    ----------
    b : pjnn_sym.pipeline.Build
        The cart-pendulum build (its nominal robot, noise gains and period).
    x : (P, 4) array
        ``[x, θ, ẋ, θ̇]`` per path.
    tau : (P,) array
        The cart's force (N).
    dW : (P, 2) array
        The Wiener increments of the period.
    model : _CartModel, optional
        The model's constants (built from ``b`` when omitted; the loops pass it once).

    Returns
    -------
    x_next : (P, 4) array
    """
    m = model or _CartModel(b)
    theta, dtheta = x[:, 1], x[:, 3]
    sin, cos = np.sin(theta), np.cos(theta)
    coupling = m.m_p * m.l * cos  # the off-diagonal entry of M(θ), per path
    h_cart = -m.m_p * m.l * sin * dtheta ** 2
    h_pole = -m.m_p * m.grav * m.l * sin
    rhs_cart = m.dt * (tau - h_cart) + m.sigma[0] * dW[:, 0]
    rhs_pole = m.dt * (0.0 - h_pole) + m.sigma[1] * dW[:, 1]
    # M⁻¹ by its determinant, in closed form: measured 2.3x (256 paths) to 3.3x (4096 paths)
    # faster than np.linalg.solve on the (P, 2, 2) stack, and equal to it to ~1e-16
    m_cart = m.m_c + m.m_p
    det = m_cart * m.inertia_p - coupling * coupling
    ddq_cart = (m.inertia_p * rhs_cart - coupling * rhs_pole) / det
    ddq_pole = (m_cart * rhs_pole - coupling * rhs_cart) / det
    x_next = np.empty_like(x)
    x_next[:, :2] = x[:, :2] + m.dt * x[:, 2:]
    x_next[:, 2] = x[:, 2] + ddq_cart
    x_next[:, 3] = x[:, 3] + ddq_pole
    return x_next


def _start(b, paths):
    """Every path's start: ``x0`` on the rig (:func:`pjnn_sym.plan.rig_start`) and the
    controller's bumpless start state, tiled to ``(paths, 4)`` and ``(paths, nxc)``."""
    x0 = rig_start(b.plan, b.design.reference.dq0)
    xc0 = b.controller.start_state(x0)
    return np.tile(x0, (paths, 1)), np.tile(xc0, (paths, 1))


def _batch_run(b, paths, steps, seed, record=None):
    """The closed loop of ``paths`` paths for ``steps`` periods; seconds of the loop alone.

    With a list ``record``, appends ``(t, xc, x, dW)`` of every step (the states before it)."""
    controller = BatchNumpyController(b)
    model = _CartModel(b)
    dt = model.dt
    sqrt_dt = np.sqrt(dt)
    rng = np.random.default_rng(seed)
    x, xc = _start(b, paths)
    start = time.perf_counter()
    for k in range(steps):
        t = k * dt
        xc_next, tau = controller.step(xc, x, t)
        dW = rng.normal(0.0, sqrt_dt, (paths, 2))
        if record is not None:
            record.append((t, xc, x, dW))
        x = batch_plant_step(b, x, tau, dW, model)
        xc = xc_next
    seconds = time.perf_counter() - start
    if record is not None:
        record.append((steps * dt, xc, x, None))
    return seconds


def numpy_batch_loop(b, paths: int, steps: int, seed: int) -> float:
    """Seconds for ``steps`` periods of the cart-pendulum's closed loop over ``paths`` paths at
    once (the batch analogue of ``cart_numpy_loop`` of benchmarks/dynamics_peers.py).

    Every path starts at ``rig_start(b.plan, b.design.reference.dq0)`` with the controller's
    ``start_state`` of it; ``t = k dt``; ``dW`` is drawn by numpy, ``rng.normal(0, √dt,
    (paths, 2))`` every step. Only the loop is timed (``time.perf_counter``).
    """
    return _batch_run(b, paths, steps, seed)


def _scalar_plant_step(model, x, tau, dW):
    """One path's Euler–Maruyama step exactly as ``cart_numpy_loop`` writes it."""
    theta, dtheta = x[1], x[3]
    m_p, l = model.m_p, model.l
    M = np.array([[model.m_c + m_p, m_p * l * np.cos(theta)],
                  [m_p * l * np.cos(theta), model.inertia_p]])
    h = np.array([-m_p * l * np.sin(theta) * dtheta ** 2, -m_p * model.grav * l * np.sin(theta)])
    dq_next = x[2:] + np.linalg.solve(M, model.dt * (np.array([tau, 0.0]) - h)
                                      + model.sigma * dW)
    return np.concatenate([x[:2] + model.dt * x[2:], dq_next])


def _relative(values, reference):
    """``max |values - reference| / peak``, ``peak`` the largest ``|reference|`` of each last-axis
    entry over the other axes (entries that are zero throughout count by their absolute
    difference)."""
    values, reference = np.asarray(values), np.asarray(reference)
    axes = tuple(range(reference.ndim - 1))
    peak = np.max(np.abs(reference), axis=axes)
    scale = np.where(peak > 0, peak, 1.0)
    return float(np.max(np.abs(values - reference) / scale))


def check_against_reference(b, paths: int = 5, steps: int = 200, seed: int = 0,
                            details: dict | None = None) -> float:
    """The batch loop against the scalar reference, path by path, and against CasADi.

    Runs the batch loop, and independently each path with ``NumpyController`` of
    :mod:`pjnn_sym.numpy_reference` and the scalar plant step of ``cart_numpy_loop`` on the same
    ``dW``; also evaluates ``b.controller.step`` (the CasADi Function) at the batch's states of
    a few steps and at random states (around ``xc0``, as tests/test_controller.py draws them)
    and compares its ``(xc_next, tau)`` with the batch controller's.

    Parameters
    ----------
    b : pjnn_sym.pipeline.Build
    paths, steps, seed : int
    details : dict, optional
        Filled with ``states`` (the returned value), ``controller_xc`` and ``controller_tau``
        (the batch controller against CasADi, relative to each entry's peak over the compared
        states), ``compared_states`` (how many) and ``saturated`` (how many of them reached
        the effort limit).

    Returns
    -------
    float
        The largest difference of the states ``x`` over the run, relative to the peak
        ``|x_i|`` of each state coordinate over the run and the paths.
    """
    record = []
    _batch_run(b, paths, steps, seed, record)
    batch_x = np.array([x for _, _, x, _ in record])  # (steps + 1, P, 4)
    model = _CartModel(b)

    reference = NumpyController(b)
    x0, xc0 = _start(b, 1)
    scalar_x = np.empty_like(batch_x)
    for p in range(paths):
        x, xc = x0[0].copy(), xc0[0].copy()
        scalar_x[0, p] = x
        for k in range(steps):
            t, _, _, dW = record[k]
            xc, tau = reference.step(xc, x, t)
            x = _scalar_plant_step(model, x, tau, dW[p])
            scalar_x[k + 1, p] = x
    states = _relative(batch_x, scalar_x)

    # the batch controller against the CasADi Function at the states of a few steps of the run,
    # and at random states (one random t per group) that reach the clips: the outer loop's lean,
    # the generator's acceleration bound and the effort limit with its anti-windup
    groups = [record[k][:3] for k in sorted({0, 1, steps // 2, steps - 1})]
    rng = np.random.default_rng(seed + 1)
    models = ("q_m", "dq_m", "q_ad", "dq_ad", "q_bm", "dq_bm")
    for _ in range(4):
        xc = np.tile(b.controller.xc0, (paths, 1))
        for name, spread in zip(models, (0.5, 0.5, 0.5, 0.5, 0.1, 0.3)):
            xc[:, b.controller.block(name).offset] += rng.normal(0.0, spread, paths)
        weights = b.controller.block("W_K").offset
        xc[:, weights:] *= 1.0 + rng.normal(0.0, 0.05, (paths, xc.shape[1] - weights))
        x = rng.normal(0.0, [1.0, 0.15, 1.0, 0.5], (paths, 4))
        groups.append((rng.uniform(-1.0, 23.0), xc, x))
    controller = BatchNumpyController(b)
    batch_xc, batch_tau, casadi_xc, casadi_tau = [], [], [], []
    for t, xc, x in groups:
        xc_next, tau = controller.step(xc, x, t)
        for p in range(paths):
            ca_xc, ca_tau = b.controller.step(xc[p], x[p], t)
            casadi_xc.append(np.array(ca_xc).ravel())
            casadi_tau.append(float(ca_tau))
            batch_xc.append(xc_next[p])
            batch_tau.append(tau[p])
    controller_xc = _relative(batch_xc, casadi_xc)
    controller_tau = _relative(np.array(batch_tau)[:, None], np.array(casadi_tau)[:, None])
    if details is not None:
        limit = b.design.limits.effort
        details.update(states=states, controller_xc=controller_xc,
                       controller_tau=controller_tau, compared_states=len(casadi_tau),
                       saturated=0 if limit is None else
                       int(np.sum(np.abs(casadi_tau) >= limit[0])))
    return states


def main(argv=None) -> None:
    """Build the cart-pendulum, print the check and the steps/s table."""
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    from pjnn_sym.workflow import load_design
    from pjnn_sym.pipeline import build

    root = Path(__file__).resolve().parent.parent
    b = build(load_design(str(root / "designs" / "cart_pendulum.py")))
    details = {}
    states = check_against_reference(b, details=details)
    print(f"check (5 paths, 200 steps): states vs pjnn_sym/numpy_reference.py {states:.3e}; "
          f"controller vs CasADi at {details['compared_states']} states: "
          f"xc_next {details['controller_xc']:.3e}, tau {details['controller_tau']:.3e} "
          f"({details['saturated']} at the effort limit)")
    worst = max(states, details["controller_xc"], details["controller_tau"])
    if not worst <= 1e-10:
        raise SystemExit(f"check failed: {worst:.3e} > 1e-10")
    steps = 200
    print(f"{'paths':>6} {'seconds':>9} {'steps/s':>12}")
    for paths in (1, 16, 256, 4096):
        seconds = numpy_batch_loop(b, paths, steps, seed=0)
        print(f"{paths:>6} {seconds:>9.4f} {paths * steps / seconds:>12.4g}")


if __name__ == "__main__":
    main()
