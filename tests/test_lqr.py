"""Stage 'lqr': the Riccati solution, CARE, Lyapunov, optimality, and the sign of (21)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from conftest import relative_error
from pjnn_sym import ValidationError
from pjnn_sym import lqr


def _problem(w):
    """``A_d, B, Q̄, S = B M_d⁻¹ Bᵀ`` of the reference model for weights ``w``."""
    A, B = lqr.reference_model(w.n_a)
    return A, B, lqr.Q_bar(w.Q), B @ np.linalg.solve(w.M_d, B.T)


def _random_weights(rng, n_a, tf=20.0):
    Q = rng.normal(size=(n_a, n_a))
    R = rng.normal(size=(n_a, n_a))
    return lqr.make_weights(Q @ Q.T + np.eye(n_a), R @ R.T + 0.1 * np.eye(n_a), 0.0, tf)


@pytest.mark.parametrize("n_a", [1, 2, 5])
def test_riccati_residual_is_zero_along_the_solution(n_a):
    rng = np.random.default_rng(n_a)
    w = _random_weights(rng, n_a)
    A, B, Qb, S = _problem(w)
    delta = 1e-3
    for tau in (0.05, 0.7, 3.0, 11.0):
        P = lqr.riccati_at(A, B, Qb, w.M_d, w.Qf, tau)
        # dP/dτ by a 4th-order central difference of the closed form
        Pm2, Pm1, Pp1, Pp2 = (lqr.riccati_at(A, B, Qb, w.M_d, w.Qf, tau + k * delta)
                              for k in (-2, -1, 1, 2))
        dP_dtau = (Pm2 - 8 * Pm1 + 8 * Pp1 - Pp2) / (12 * delta)
        residual = dP_dtau - (P @ A + A.T @ P - P @ S @ P + Qb)  # -Ṗ = dP/dτ
        assert np.max(np.abs(residual)) < 1e-8 * (1 + np.max(np.abs(P @ S @ P)))
        assert np.max(np.abs(P - P.T)) == 0.0
        assert np.min(np.linalg.eigvalsh(P)) > -1e-12


@pytest.mark.parametrize("n_a", [1, 3, 5])
def test_grid_solution_equals_scipy_ode(n_a):
    """Cross-check with solve_ivp (DOP853, rtol 1e-12) on the plain Riccati ODE, 5 s back."""
    rng = np.random.default_rng(10 + n_a)
    w = _random_weights(rng, n_a)
    A, B, Qb, S = _problem(w)
    t = np.linspace(0.0, 20.0, 2001)
    ric = lqr.riccati(A, B, Qb, w.M_d, w.Qf, t)

    def rhs(_t, p):
        P = p.reshape(A.shape)
        return -(P @ A + A.T @ P - P @ S @ P + Qb).ravel()

    ode = solve_ivp(rhs, (20.0, 15.0), np.zeros(A.size), method="DOP853", rtol=1e-12,
                    atol=1e-13, t_eval=[19.0, 15.0])
    assert relative_error(ric.P[1900], ode.y[:, 0].reshape(A.shape)) < 1e-10
    assert relative_error(ric.P[1500], ode.y[:, 1].reshape(A.shape)) < 1e-10


@pytest.mark.parametrize("n_a", [1, 3, 5])
def test_P_t0_converges_to_care(n_a):
    rng = np.random.default_rng(20 + n_a)
    w = _random_weights(rng, n_a)
    A, B, Qb, _ = _problem(w)
    P_care = sla.solve_continuous_are(A, B, Qb, w.M_d)
    errors = [relative_error(lqr.riccati_at(A, B, Qb, w.M_d, w.Qf, tau), P_care)
              for tau in (1.0, 5.0, 20.0, 60.0, 200.0)]
    assert all(b <= a for a, b in zip(errors, errors[1:])), errors
    assert errors[0] > 1e-3
    assert errors[-1] < 1e-10


def test_scalar_closed_form():
    """``dp/dτ = 2 a p - (b²/r) p² + q``, ``p(0) = 0``: ``p = q (e^{2βτ} - 1) / ((β - a) e^{2βτ} + β + a)``."""
    a, b, q, r = 0.7, 1.3, 2.0, 0.5
    k = b * b / r
    beta = np.sqrt(a * a + k * q)
    A, B, Q, R, Qf = (np.array([[v]]) for v in (a, b, q, r, 0.0))
    t = np.linspace(0.0, 4.0, 401)
    ric = lqr.riccati(A, B, Q, R, Qf, t)
    tau = 4.0 - t
    grow = np.exp(2 * beta * tau)
    expected = q * (grow - 1) / ((beta - a) * grow + beta + a)
    assert np.max(np.abs(ric.P[:, 0, 0] - expected) / (expected + 1e-300)) < 1e-12
    assert ric.P_inf[0, 0] == pytest.approx((a + beta) / k, rel=1e-13)


@pytest.mark.parametrize("n", [2, 4, 10])
def test_long_horizon_ten_states_stays_psd_and_accurate(n):
    """2(n-1) up to 10 states over 60 s: symmetric PSD at every node, P(t0) at the CARE."""
    n_a = n // 2
    rng = np.random.default_rng(30 + n)
    w = _random_weights(rng, n_a, tf=60.0)
    A, B, Qb, _ = _problem(w)
    t = np.linspace(0.0, 60.0, 6001)
    ric = lqr.riccati(A, B, Qb, w.M_d, w.Qf, t)
    assert np.max(np.abs(ric.P - np.transpose(ric.P, (0, 2, 1)))) == 0.0
    assert min(np.linalg.eigvalsh(P)[0] for P in ric.P) > -1e-12
    # an independent check of a node in the middle: the closed form evaluated directly
    assert relative_error(ric.P[3000], lqr.riccati_at(A, B, Qb, w.M_d, w.Qf, 30.0)) < 1e-11


def test_lyapunov_solves_35_and_rejects_non_hurwitz():
    A_m = np.array([[0.0, 1.0], [-4.0, -2.0]])
    Q_m = np.diag([3.0, 1.0])
    P_m = lqr.lyapunov(A_m, Q_m, "A_m")
    assert relative_error(P_m @ A_m + A_m.T @ P_m, -Q_m) < 1e-13
    assert np.min(np.linalg.eigvalsh(P_m)) > 0
    with pytest.raises(ValidationError, match=r"A_m: is not Hurwitz .* expected a matrix whose eigenvalues"):
        lqr.lyapunov(np.array([[0.0, 1.0], [4.0, -2.0]]), Q_m, "A_m")
    with pytest.raises(ValidationError, match=r"Q for A_W: is not positive definite"):
        lqr.lyapunov(A_m, -Q_m, "A_W")


# ---- optimality: the law of (20)-(22) is not beaten by a direct transcription of (19) ----

def _simulate_cost(solution: lqr.FiniteHorizonLqr, qd, dqd, control, substeps=20):
    """Integrate x' = A_d x + B u(t, x) and the cost (19) with RK4 on a fine grid."""
    w = solution.weights
    A, B = lqr.reference_model(1)
    Qb = lqr.Q_bar(w.Q)
    h = solution.step / substeps
    x = np.array([qd(0.0), dqd(0.0)])
    cost = 0.0

    def running(time, state):
        u = control(time, state)
        err = state - np.array([qd(time), dqd(time)])
        return err @ Qb @ err + u @ w.M_d @ u, A @ state + B @ u

    time = w.t0
    for _ in range(int(round((w.tf - w.t0) / h))):
        l1, k1 = running(time, x)
        l2, k2 = running(time + h / 2, x + h / 2 * k1)
        l3, k3 = running(time + h / 2, x + h / 2 * k2)
        l4, k4 = running(time + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        cost += h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        time += h
    return cost


def _lqr_law(solution):
    def control(time, state):
        k = min(int((time - solution.weights.t0) / solution.step), len(solution.t) - 2)
        frac = (time - solution.t[k]) / solution.step
        K = (1 - frac) * np.hstack([solution.K_d[k], solution.C_d[k]]) \
            + frac * np.hstack([solution.K_d[k + 1], solution.C_d[k + 1]])
        F = (1 - frac) * solution.F_eta[k] + frac * solution.F_eta[k + 1]
        return -np.linalg.solve(solution.weights.M_d, K @ state + F)
    return control


@pytest.fixture(scope="module")
def tracking_problem():
    w = lqr.make_weights([[50.0]], [[1.0]], 0.0, 10.0)
    qd, dqd = np.sin, np.cos
    corrected = lqr.solve_tracking(w, lambda t: np.array([qd(t), dqd(t)]), 0.01)
    printed = lqr.solve_tracking(w, lambda t: np.array([qd(t), dqd(t)]), 0.01, costate_sign=+1.0)
    return w, qd, dqd, corrected, printed


def test_lqr_law_is_not_beaten_by_direct_transcription(tracking_problem):
    w, qd, dqd, corrected, _ = tracking_problem
    J_lqr = _simulate_cost(corrected, qd, dqd, _lqr_law(corrected))
    # direct transcription of (19): piecewise-constant u on 500 intervals, exact double-integrator
    # steps, trapezoidal cost; solved as a QP with CasADi Opti + IPOPT
    N = 500
    h = (w.tf - w.t0) / N
    opti = ca.Opti()
    X = opti.variable(2, N + 1)
    U = opti.variable(1, N)
    opti.subject_to(X[:, 0] == ca.DM([qd(0.0), dqd(0.0)]))
    cost = 0
    for k in range(N):
        opti.subject_to(X[0, k + 1] == X[0, k] + h * X[1, k] + 0.5 * h * h * U[k])
        opti.subject_to(X[1, k + 1] == X[1, k] + h * U[k])
        e0, e1 = X[0, k] - qd(k * h), X[0, k + 1] - qd((k + 1) * h)
        cost += 0.5 * h * w.Q[0, 0] * (e0 ** 2 + e1 ** 2) + h * w.M_d[0, 0] * U[k] ** 2
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    u_qp = np.array(opti.solve().value(U)).ravel()
    J_qp = _simulate_cost(corrected, qd, dqd,
                          lambda time, _x: np.array([u_qp[min(int(time / h), N - 1)]]))
    assert J_lqr <= J_qp * (1 + 1e-4), (J_lqr, J_qp)
    assert J_qp <= J_lqr * 1.05  # the transcription is close: the comparison is meaningful


def test_printed_sign_of_21_gives_a_higher_cost(tracking_problem):
    _, qd, dqd, corrected, printed = tracking_problem
    J_corrected = _simulate_cost(corrected, qd, dqd, _lqr_law(corrected))
    J_printed = _simulate_cost(printed, qd, dqd, _lqr_law(printed))
    assert J_printed > 10 * J_corrected, (J_printed, J_corrected)


def test_steady_state_costate_for_a_constant_set_point():
    """correction (22): for a constant set-point, far from tf, s = -P q̄_d."""
    w = lqr.make_weights(np.diag([10.0, 20.0]), np.diag([1.0, 2.0]), 0.0, 30.0)
    target = np.array([0.3, -0.2, 0.0, 0.0])
    solution = lqr.solve_tracking(w, lambda t: target, 0.05)
    assert relative_error(solution.s[0], -solution.P[0] @ target) < 1e-9


@pytest.mark.parametrize("kwargs, message", [
    (dict(Q=[[-1.0]], M_d=[[1.0]], t0=0, tf=1), r"lqr\.Q: is not positive definite"),
    (dict(Q=[[1.0]], M_d=[[0.0]], t0=0, tf=1), r"lqr\.M_d: is not positive definite"),
    (dict(Q=[[1.0, 2.0], [0.0, 1.0]], M_d=np.eye(2), t0=0, tf=1), r"lqr\.Q: is not symmetric"),
    (dict(Q=[[1.0]], M_d=np.eye(2), t0=0, tf=1), r"lqr\.M_d: has shape \(2, 2\); expected shape \(1, 1\)"),
    (dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=0), r"lqr\.tf: 0\.0 s is not after t0 = 0\.0 s"),
    (dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=-1), r"lqr\.tf: .* expected a horizon end tf > t0"),
    (dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, Qf=-np.eye(2)), r"lqr\.Qf: is not positive semi-definite"),
    (dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, Qf=np.eye(3)), r"lqr\.Qf: has shape \(3, 3\)"),
])
def test_bad_weights_are_rejected(kwargs, message):
    with pytest.raises(ValidationError, match=message):
        lqr.make_weights(**kwargs)
