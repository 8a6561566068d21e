"""Stage 'lqr' — the optimal reference model (paper eqs. (13)–(22), corrected (21)).

The reference model ``q̄̇_m = A_d q̄_m + B u`` (16), ``u = q̈_m``, minimises

    P_I = ∫ (q̄_m - q̄_d)ᵀ Q̄ (q̄_m - q̄_d) + uᵀ M_d u dt + (q̄_m - q̄_d)ᵀ Q_f (q̄_m - q̄_d)|_{t_f}

(19) (correction (15): accelerations are penalised). Its solution is ``u = -M_d⁻¹ Bᵀ (P q̄_m + s)``
(20) with the Riccati equation ``-Ṗ = P A_d + A_dᵀ P - P S P + Q̄``, ``S = B M_d⁻¹ Bᵀ``,
``P(t_f) = Q_f``, and the costate ``-ṡ = (A_d - S P)ᵀ s - Q̄ q̄_d``, ``s(t_f) = -Q_f q̄_d(t_f)``
(21), docs/method.md: the printed ``+ Q̄ q̄_d`` gives the wrong law). Then ``[K_d, C_d] = Bᵀ P`` and
``F_η = Bᵀ s`` (22).

The Riccati equation is not integrated: with the CARE solution ``P_∞``, ``A_cl = A_d - S P_∞``
(Hurwitz) and ``τ = t_f - t``, its exact solution is

    P(t) = P_∞ + E(τ)ᵀ (I + X_f G(τ))⁻¹ X_f E(τ),   X_f = Q_f - P_∞,
    E(τ) = exp(A_cl τ),   G(τ) = ∫₀^τ exp(A_cl σ) S exp(A_clᵀ σ) dσ,

(the deviation ``X = P - P_∞`` obeys a Riccati equation without constant term, whose inverse
obeys a linear Lyapunov equation). On a uniform grid ``E`` and ``G`` follow from one Van Loan
exponential of step ``h`` by ``E(τ+h) = E(h) E(τ)``, ``G(τ+h) = G(h) + E(h) G(τ) E(h)ᵀ``: every
node is exact to rounding, there is no integration error to accumulate, ``P`` stays symmetric
and it converges to ``P_∞`` for long horizons. The costate ``s`` is linear and is integrated
with scipy's DOP853 against the exact ``P``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from . import validate
from .errors import ModelError, ValidationError

MAX_GRID_NODES = 50_000  # nodes of the table grid (22 s at 0.44 ms); the shipped designs use 4401


def reference_model(n_a: int) -> tuple[np.ndarray, np.ndarray]:
    """``A_d`` and ``B`` of (16)–(17) for ``n_a = n - 1`` actuated joints (double integrators)."""
    zero, eye = np.zeros((n_a, n_a)), np.eye(n_a)
    A_d = np.block([[zero, eye], [zero, zero]])  # (17)
    B = np.vstack([zero, eye])  # (12)
    return A_d, B


def Q_bar(Q: np.ndarray) -> np.ndarray:
    """``Q̄ = diag(Q, 0)`` of (18)."""
    n_a = Q.shape[0]
    return np.block([[Q, np.zeros((n_a, n_a))], [np.zeros((n_a, n_a)), np.zeros((n_a, n_a))]])


def care(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stabilising solution of ``A ᵀP + P A - P B R⁻¹ Bᵀ P + Q = 0`` (scipy)."""
    P = sla.solve_continuous_are(A, B, Q, R)
    return 0.5 * (P + P.T)


def lyapunov(A: np.ndarray, Q: np.ndarray, name: str = "A") -> np.ndarray:
    """``P`` solving ``P A + Aᵀ P = -Q`` for a Hurwitz ``A`` (e.g. (35): ``P_m`` from ``A_m``,
    ``Q_m``; Theorem 2: ``P_W`` from ``A_W``, ``Q_W``).

    Raises
    ------
    ValidationError
        If ``A`` is not Hurwitz (the solution would not be positive definite), or ``Q`` is not SPD.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    validate.check_array(name, A, (n, n))
    Q = validate.check_spd(f"Q for {name}", Q, n)
    eigenvalues = np.linalg.eigvals(A)
    if np.max(eigenvalues.real) >= 0.0:
        raise ValidationError(name, "is not Hurwitz (eigenvalues "
                              + np.array2string(eigenvalues, precision=4) + ")",
                              "a matrix whose eigenvalues all have negative real part")
    P = sla.solve_continuous_lyapunov(A.T, -Q)  # Aᵀ P + P A = -Q
    return 0.5 * (P + P.T)


@dataclass(frozen=True)
class LqrWeights:
    """Validated weights and horizon of (19).

    Parameters
    ----------
    Q : (n-1)×(n-1) SPD
        Tracking weight on ``q_m - q_d``.
    M_d : (n-1)×(n-1) SPD
        Acceleration weight; also the reference model's inertia (13).
    t0, tf : float
        Horizon, ``tf > t0`` (s).
    Qf : 2(n-1)×2(n-1) PSD, optional
        Terminal weight (default zero, as in the paper).
    """

    Q: np.ndarray
    M_d: np.ndarray
    t0: float
    tf: float
    Qf: np.ndarray

    @property
    def n_a(self) -> int:
        return self.Q.shape[0]


def _square(name: str, value: object) -> np.ndarray:
    """A weight as a float matrix (a scalar is 1×1), or a named error if it is not numeric."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(name, f"{value!r} is not a numeric matrix",
                              "a symmetric positive definite matrix of numbers") from None
    return np.atleast_2d(array) if array.ndim < 2 else array


def make_weights(Q, M_d, t0: float, tf: float, Qf=None, n_a: int | None = None) -> LqrWeights:
    """Validate and freeze the LQR weights (names match the design fields)."""
    Q_arr = _square("lqr.Q", Q)
    n = Q_arr.shape[0] if n_a is None else n_a
    Q_arr = validate.check_spd("lqr.Q", Q_arr, n)
    M_arr = validate.check_spd("lqr.M_d", _square("lqr.M_d", M_d), n)
    t0 = validate.check_real("lqr.t0", t0)
    tf = validate.check_real("lqr.tf", tf)
    if tf <= t0:
        raise ValidationError("lqr.tf", f"{tf!r} s is not after t0 = {t0!r} s",
                              "a horizon end tf > t0")
    Qf_arr = np.zeros((2 * n, 2 * n)) if Qf is None else validate.check_spd(
        "lqr.Qf", Qf, 2 * n, semidefinite=True)
    for array in (Q_arr, M_arr, Qf_arr):
        array.setflags(write=False)
    return LqrWeights(Q_arr, M_arr, t0, tf, Qf_arr)


@dataclass(frozen=True)
class Riccati:
    """``P(t)`` of the finite-horizon Riccati equation on a uniform grid, and ``P_∞``."""

    t: np.ndarray
    P: np.ndarray  # (N, 2n_a, 2n_a)
    P_inf: np.ndarray
    A_cl: np.ndarray


def _van_loan(A: np.ndarray, S: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``exp(A h)`` and ``∫₀^h exp(A σ) S exp(Aᵀ σ) dσ`` from one block exponential."""
    n = A.shape[0]
    block = np.block([[A, S], [np.zeros((n, n)), -A.T]])
    F = sla.expm(block * h)
    E = F[:n, :n]
    G = F[:n, n:] @ E.T
    return E, 0.5 * (G + G.T)


class _ClosedForm:
    """``P(τ) = P_∞ + E(τ)ᵀ (I + X_f G(τ))⁻¹ X_f E(τ)`` for one problem (CARE solved once)."""

    def __init__(self, A, B, Qbar, R, Qf):
        self.P_inf = care(A, B, Qbar, R)
        self.S = B @ np.linalg.solve(R, B.T)
        self.A_cl = A - self.S @ self.P_inf
        self.X_f = Qf - self.P_inf
        self.eye = np.eye(A.shape[0])

    def P(self, E: np.ndarray, G: np.ndarray) -> np.ndarray:
        X = E.T @ np.linalg.solve(self.eye + self.X_f @ G, self.X_f) @ E
        return self.P_inf + 0.5 * (X + X.T)

    def at(self, tau: float) -> np.ndarray:
        return self.P(*_van_loan(self.A_cl, self.S, tau))


def riccati(A: np.ndarray, B: np.ndarray, Qbar: np.ndarray, R: np.ndarray, Qf: np.ndarray,
            t: np.ndarray) -> Riccati:
    """Exact ``P(t)`` on the uniform grid ``t`` (``t[-1] = t_f``), see the module docstring."""
    t = np.asarray(t, dtype=float)
    steps = np.diff(t)
    h = float(steps[0])
    if np.max(np.abs(steps - h)) > 1e-9 * max(h, 1.0):
        raise ValidationError("t", "is not a uniform grid", "equally spaced times")
    form = _ClosedForm(A, B, Qbar, R, Qf)
    E_h, G_h = _van_loan(form.A_cl, form.S, h)
    n = A.shape[0]
    E, G = np.eye(n), np.zeros((n, n))
    P = np.empty((len(t), n, n))
    for k in range(len(t) - 1, -1, -1):
        P[k] = form.P(E, G)
        E = E_h @ E  # E(τ + h) = E(h) E(τ)
        G = G_h + E_h @ G @ E_h.T  # G(τ + h) = G(h) + E(h) G(τ) E(h)ᵀ
    return Riccati(t, P, form.P_inf, form.A_cl)


def riccati_at(A: np.ndarray, B: np.ndarray, Qbar: np.ndarray, R: np.ndarray, Qf: np.ndarray,
               tau: float) -> np.ndarray:
    """``P`` at time-to-go ``τ = t_f - t`` (any ``τ ≥ 0``), by the same closed form."""
    return _ClosedForm(A, B, Qbar, R, Qf).at(tau)


@dataclass(frozen=True)
class FiniteHorizonLqr:
    """The tabulated optimal reference model of (20)–(22) on a uniform grid.

    Attributes
    ----------
    t : (N,)
        Grid (s), ``t[0] = t0``, ``t[-1] = tf``.
    P : (N, 2n_a, 2n_a)
        Riccati solution.
    s : (N, 2n_a)
        Costate of the corrected (21).
    K_d, C_d : (N, n_a, n_a)
        ``[K_d, C_d] = Bᵀ P`` (22).
    F_eta : (N, n_a)
        ``F_η = Bᵀ s`` (22).
    qbar_d : (N, 2n_a)
        The desired ``q̄_d`` the table was solved for.
    P_inf : (2n_a, 2n_a)
        CARE solution (the ``t0 → -∞`` limit).
    """

    weights: LqrWeights
    t: np.ndarray
    P: np.ndarray
    s: np.ndarray
    K_d: np.ndarray
    C_d: np.ndarray
    F_eta: np.ndarray
    qbar_d: np.ndarray
    P_inf: np.ndarray

    @property
    def step(self) -> float:
        return float(self.t[1] - self.t[0])

    def control(self, k: int, qbar_m: np.ndarray) -> np.ndarray:
        """``u = -M_d⁻¹ (Bᵀ P q̄_m + Bᵀ s)`` (20) at grid node ``k``."""
        gain = np.hstack([self.K_d[k], self.C_d[k]])
        return -np.linalg.solve(self.weights.M_d, gain @ qbar_m + self.F_eta[k])


def time_grid(weights: LqrWeights, step: float) -> np.ndarray:
    """The uniform grid ``t0, t0 + step, …, tf`` of the tables; ``step`` must divide the horizon."""
    step = validate.check_positive("lqr.step", step, "s")
    span = weights.tf - weights.t0
    if span / step > MAX_GRID_NODES:
        raise ValidationError("lqr.step", f"{step!r} s over [{weights.t0:g}, {weights.tf:g}] s "
                              f"gives {span / step:.3g} grid nodes",
                              f"at most {MAX_GRID_NODES} nodes (a step >= {span / MAX_GRID_NODES:.3g}"
                              " s): every node is a row of the generated tables")
    count = int(round(span / step))
    if count < 2 or abs(count * step - span) > 1e-9 * span:
        raise ValidationError("lqr.step", f"{step!r} s does not divide the horizon "
                              f"[{weights.t0}, {weights.tf}] s into at least 2 steps",
                              "a step that divides tf - t0 into a whole number (>= 2) of steps")
    return np.linspace(weights.t0, weights.tf, count + 1)


def solve_tracking(weights: LqrWeights, qbar_d: Callable[[float], np.ndarray],
                   step: float, costate_sign: float = -1.0) -> FiniteHorizonLqr:
    """Solve (19) for the desired trajectory ``qbar_d(t) -> [q_d; q̇_d]`` on a grid of ``step``.

    ``costate_sign = -1`` is the corrected (21); ``+1`` reproduces the printed sign (kept only so
    that a test can show that it gives a worse law).
    """
    t = time_grid(weights, step)
    n_a = weights.n_a
    A_d, B = reference_model(n_a)
    Qb = Q_bar(weights.Q)
    ric = riccati(A_d, B, Qb, weights.M_d, weights.Qf, t)
    form = _ClosedForm(A_d, B, Qb, weights.M_d, weights.Qf)

    def costate(time: float, s: np.ndarray) -> np.ndarray:
        A_cl = A_d - form.S @ form.at(weights.tf - time)
        return -(A_cl.T @ s) - costate_sign * (Qb @ qbar_d(time))  # (21), corrected: -Q̄ q̄_d

    s_final = -weights.Qf @ np.asarray(qbar_d(weights.tf), dtype=float)
    solution = solve_ivp(costate, (weights.tf, weights.t0), s_final, method="DOP853",
                         t_eval=t[::-1], rtol=1e-11, atol=1e-12)
    if not solution.success:
        raise ModelError(f"the costate (21) integration failed: {solution.message}")
    s = solution.y.T[::-1]
    BtP = np.einsum("ij,kjl->kil", B.T, ric.P)
    qd = np.array([qbar_d(time) for time in t])
    return FiniteHorizonLqr(weights, t, ric.P, s, BtP[:, :, :n_a], BtP[:, :, n_a:],
                            s @ B, qd, ric.P_inf)
