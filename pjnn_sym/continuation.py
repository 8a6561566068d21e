"""Stage 'continuation': the reference past the finite horizon, so that the controller runs for
as long as it is called.

The finite-horizon LQR (19)–(21) ends at ``t_f`` and its gains fade towards ``Q_f`` before it;
nothing in the method makes the controller a ``t_f``-second one. Past the switch time ``t_s``
(:func:`pjnn_sym.controller.usable_end`, the last time at which the tabulated gains are at their
steady state, on the control period's grid) the reference table is replaced by one of two
continuations:

periodic (a target of period ``P``, declared as ``plan.period`` or found in the target's text)
    The gains are the steady-state Riccati gains ``[K_d, C_d] = Bᵀ P_∞`` (22). The plan over the
    last period before ``t_s``, ``w(τ) = plan(t_s - P + τ)``, is closed into a periodic one,
    ``w_c(τ) = w(τ) + (1 - τ/P) (w(P) - w(0))``, which starts at the plan's value at ``t_s`` and
    returns to it after ``P`` (the closure residual ``w(P) - w(0)`` is the plan's drift over one
    period: 2.7 mm of cart on the cart-pendulum; it is reported and bounded). The costate is the
    periodic solution of (21) for that plan with ``P_∞``:
    ``ṡ = -(A_d - S P_∞)ᵀ s + Q̄ q̄_d^c(τ)``, ``s(0) = s(P)``, found exactly from one backward
    integration (scipy DOP853) and the monodromy ``Φ = exp((A_d - S P_∞)ᵀ P)``:
    ``s(P) = (I - Φ)⁻¹ s_0(0)``, with ``s_0`` the solution ending at zero. ``F_η = Bᵀ s``.
    At time ``t > t_s`` the controller reads this table at ``τ = (t - t_s) mod P`` and the
    target at ``t_s + τ``: the same value as at ``t`` for a target of period ``P``.
hold (a target at rest at ``t_s``)
    Time stops at ``t_s``: the last posture of the plan is held by the tabulated (steady-state)
    gains. A target that is still moving at ``t_s`` and has no period is refused, since holding
    its last value would ask for a constant acceleration.

The controller's own time input stays in ``[t_0, t_s + P]``, so the generated C (float too) never
evaluates the target or the tables at a large time; the typed C API computes ``τ`` from an
integer tick count (docs/deploying.md).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from . import validate
from .errors import ModelError, ValidationError
from .lqr import FiniteHorizonLqr, reference_model
from .plan import Plan, PassiveTarget, parse_expression

CLOSURE_TOLERANCE = 0.2  # largest closure residual of a plan column, relative to its range
REST_TOLERANCE = 1e-6  # |q̇_bd|, |q̈_bd| (rad/s, rad/s²) and |q̇_ad|, |v| of the plan: at rest
PERIOD_CHECK_POINTS = 64  # samples of q_bd(t + P) = q_bd(t) over the horizon
PERIOD_CHECK_TOLERANCE = 1e-9  # relative to the target's peak
PERIOD_MULTIPLES = 12  # a detected period is the smallest multiple of a trigonometric term's
PERIODIC_FUNCTIONS = {"sin": 2.0 * math.pi, "cos": 2.0 * math.pi, "tan": math.pi}


@dataclass(frozen=True, eq=False)
class Continuation:
    """How the reference continues past ``t_switch``.

    Attributes
    ----------
    kind : {"periodic", "hold"}
    t_switch : float
        The switch time (s), a whole number ``k_switch`` of control periods after ``t0``.
    k_switch : int
        ``(t_switch - t0) / dt``.
    period : float or None
        ``P`` (s) of a periodic continuation.
    source : str
        ``"declared"`` (plan.period), ``"detected"`` (from the target's text) or ``"rest"``.
    tau : (N+1,) array or None
        The periodic table's grid over ``[0, P]``.
    rows : (N+1, columns) array or None
        ``[vec K_d, vec C_d, F_η, q_ad^c, q̇_ad^c, v^c]`` on ``tau`` (the reference table's
        columns; first and last rows equal).
    residual : dict
        Closure residual ``|w(P) - w(0)|`` of each plan block (max over joints), and relative to
        the block's range over the plan (``"<block>_relative"``).
    jump : dict
        ``|periodic(0) - finite(t_switch)|`` of the gain and costate blocks at the switch.
    """

    kind: str
    t_switch: float
    k_switch: int
    period: float | None
    source: str
    tau: np.ndarray | None = None
    rows: np.ndarray | None = None
    residual: dict | None = None
    jump: dict | None = None

    def effective_time(self, t):
        """The time the controller evaluates the target and the tables at, as a CasADi
        expression of ``t``: ``t`` up to ``t_switch``, then ``t_switch + (t - t_switch) mod P``
        (periodic) or ``t_switch`` (hold)."""
        if self.kind == "hold":
            return ca.fmin(t, self.t_switch)
        return ca.if_else(t <= self.t_switch, t,
                          self.t_switch + ca.fmax(ca.fmod(t - self.t_switch, self.period), 0.0))

    def as_dict(self) -> dict:
        out = {"kind": self.kind, "t_switch": self.t_switch, "k_switch": self.k_switch,
               "period": self.period, "source": self.source}
        if self.kind == "periodic":
            out["nodes"] = int(self.tau.size)
            out["closure_residual"] = {k: _shown(v) for k, v in self.residual.items()}
            out["switch_jump"] = {k: _shown(v) for k, v in self.jump.items()}
        return out


SHOWN_FLOOR = 1e-9  # a measured residual below it is rounding, whose digits vary by machine


def _shown(value: float) -> float:
    """A measurement as the manifest and the report show it: 3 significant digits, 0 below
    :data:`SHOWN_FLOOR` (so that the generated files do not depend on the machine)."""
    return 0.0 if abs(value) < SHOWN_FLOOR else float(f"{value:.3g}")


def _trig_periods(text: str) -> list[float]:
    """The periods ``2π/|ω|`` (``π/|ω|`` for tan) of the trigonometric terms of ``text`` whose
    argument is ``ω t + c`` with a constant ``ω ≠ 0``."""
    periods = []
    for node in ast.walk(ast.parse(text, mode="eval")):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in PERIODIC_FUNCTIONS and len(node.args) == 1:
            t, arg = parse_expression(ast.unparse(node.args[0]))
            rate = ca.jacobian(arg, t)
            if ca.depends_on(rate, t):
                continue
            omega = abs(float(ca.evalf(rate)))
            if omega > 0.0:
                periods.append(PERIODIC_FUNCTIONS[node.func.id] / omega)
    return periods


def _is_period(target: PassiveTarget, period: float, t0: float, tf: float) -> bool:
    """``q_bd(t + P) = q_bd(t)`` (and its two derivatives) at sampled ``t`` of the horizon."""
    fn = target.function()
    t = np.linspace(t0, tf, PERIOD_CHECK_POINTS)
    now = np.vstack([np.array(v).ravel() for v in fn.map(t.size)(t.reshape(1, -1))])
    later = np.vstack([np.array(v).ravel() for v in fn.map(t.size)((t + period).reshape(1, -1))])
    scale = np.maximum(np.max(np.abs(now), axis=1, keepdims=True), 1e-12)
    return bool(np.all(np.abs(later - now) <= PERIOD_CHECK_TOLERANCE * scale))


def target_period(target: PassiveTarget, declared: object, t0: float, tf: float
                  ) -> tuple[float | None, str]:
    """The continuation's period: ``declared`` (``plan.period``: a number > 0 checked against
    the target, ``None`` for no period, or ``"auto"``), with ``"auto"`` the smallest multiple
    (up to :data:`PERIOD_MULTIPLES`) of a trigonometric term's period that is a period of the
    whole target. Returns ``(P or None, source)``."""
    if declared is None:
        return None, "rest"
    if isinstance(declared, str):
        if declared != "auto":
            raise ValidationError("plan.period", f"{declared!r}",
                                  "a period in s (> 0), None (the target ends at rest) or 'auto'")
        candidates = sorted({m * p for p in _trig_periods(target.text)
                             for m in range(1, PERIOD_MULTIPLES + 1)})
        for period in candidates:
            if _is_period(target, period, t0, tf):
                return period, "detected"
        return None, "rest"
    period = validate.check_positive("plan.period", declared, "s")
    if not _is_period(target, period, t0, tf):
        raise ValidationError("plan.period", f"{period!r} s is not a period of q_bd(t) = "
                              f"{target.text!r} (q_bd(t + P) differs from q_bd(t))",
                              "the target's period, None (a target that ends at rest) or 'auto'")
    return period, "declared"


def switch_tick(t_end: float, t0: float, dt: float) -> tuple[int, float]:
    """``(k_s, t_s)``: the last whole control period at or before ``t_end``."""
    k = int(math.floor((t_end - t0) / dt + 1e-9))
    return k, float(round(t0 + k * dt, 12))


def continue_reference(solution: FiniteHorizonLqr, plan: Plan, target: PassiveTarget,
                       period: float | None, source: str, t_end: float,
                       dt: float) -> Continuation:
    """The continuation of the reference table past ``t_end`` (module docstring).

    Parameters
    ----------
    solution : FiniteHorizonLqr
        The finite-horizon LQR on the plan (its ``P_∞`` and grid).
    plan : Plan
    target : PassiveTarget
    period : float or None
        The target's period (:func:`target_period`; None: hold).
    source : str
        Where the period came from (:func:`target_period`).
    t_end : float
        The end of the steady-state range of the tables (:func:`controller.usable_end`).
    dt : float
        The control period (the switch is on its grid).

    Raises
    ------
    ValidationError
        The horizon is shorter than a period
        before ``t_end``; a target without a period is still moving at ``t_end``; the plan
        drifts over a period by more than :data:`CLOSURE_TOLERANCE` of its range.
    """
    weights = solution.weights
    k_switch, t_switch = switch_tick(t_end, weights.t0, dt)
    if period is None:
        return _hold(plan, target, t_switch, k_switch, source)
    if t_switch - period < weights.t0 - 1e-12:
        raise ValidationError("lqr.tf", f"{weights.tf:g} s leaves [{weights.t0:g}, "
                              f"{t_switch:g}] s of steady-state gains, shorter than the target's "
                              f"period {period:.6g} s", "a horizon with at least one period of "
                              "the target before the gains fade (a longer lqr.tf)")
    return _periodic(solution, plan, period, source, t_switch, k_switch)


def period_grid(period: float, step: float) -> np.ndarray:
    """The periodic table's grid over ``[0, P]``, its step the nearest to ``step``."""
    return np.linspace(0.0, period, max(2, int(round(period / step))) + 1)


def closed_window(t: np.ndarray, rows: np.ndarray, t_switch: float, period: float,
                  tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The last period before ``t_switch`` of the tabulated ``rows`` (on the grid ``t``, read by
    a cubic spline), closed: ``w(τ) + (1 - τ/P)(w(P) - w(0))`` on ``tau``; with the drift
    ``w(P) - w(0)``. The first and last rows are equal, and equal the rows' value at
    ``t_switch``."""
    window = CubicSpline(t, rows, axis=0)(t_switch - period + tau)
    drift = window[-1] - window[0]
    closed = window + (1.0 - tau / period)[:, None] * drift
    closed[0] = closed[-1]  # exactly periodic (the two equal up to rounding)
    return closed, drift


def continued_table(name: str, t: np.ndarray, rows: np.ndarray, continuation: Continuation,
                    periodic_rows: np.ndarray | None) -> ca.Function:
    """``t -> row``: linear interpolation of ``rows`` on the uniform grid ``t`` up to the switch
    (``t`` clamped below at ``t[0]``), then of ``periodic_rows`` on the continuation's grid at
    ``(t - t_s) mod P``, or the row at ``t_s`` held. The rows are used as given (round them
    first where they must be the same on every machine)."""
    sym = ca.MX.sym("t")
    t_s = continuation.t_switch
    # the grids are uniform: "exact" lookup finds the interval in O(1), not by bisection
    finite = ca.interpolant(f"{name}_table", "linear", [t.tolist()],
                            np.asarray(rows).ravel().tolist(), {"lookup_mode": ["exact"]})
    values = finite(ca.fmin(ca.fmax(sym, float(t[0])), t_s))
    if continuation.kind == "periodic":
        periodic = ca.interpolant(f"{name}_periodic", "linear", [continuation.tau.tolist()],
                                  np.asarray(periodic_rows).ravel().tolist(),
                                  {"lookup_mode": ["exact"]})
        phase = ca.fmax(ca.fmod(sym - t_s, continuation.period), 0.0)
        values = ca.if_else(sym <= t_s, values, periodic(phase))
    return ca.Function(f"{name}_values", [sym], [values], ["t"], ["values"])


def _hold(plan: Plan, target: PassiveTarget, t_switch: float, k_switch: int,
          source: str) -> Continuation:
    _, dq_bd, ddq_bd = (float(v) for v in target.function()(t_switch))
    k = int(np.argmin(np.abs(plan.t - t_switch)))
    moving = max(abs(dq_bd), abs(ddq_bd), float(np.max(np.abs(plan.dq_ad[k]))),
                 float(np.max(np.abs(plan.v[k]))))
    if moving > REST_TOLERANCE:
        raise ValidationError("plan.period", f"the target {target.text!r} has no period and the "
                              f"plan is not at rest at t = {t_switch:g} s (speed or acceleration "
                              f"{moving:.3g}), so its last posture cannot be held",
                              "the target's period (plan.period, s), or a target that comes to "
                              "rest before the gains fade")
    return Continuation("hold", t_switch, k_switch, None, source)


def _periodic(solution: FiniteHorizonLqr, plan: Plan, period: float, source: str,
              t_switch: float, k_switch: int) -> Continuation:
    weights = solution.weights
    n_a = weights.n_a
    tau = period_grid(period, solution.step)
    closed, drift = closed_window(plan.t, np.hstack([plan.q_ad, plan.dq_ad, plan.v]), t_switch,
                                  period, tau)
    blocks = {"q_ad": slice(0, n_a), "dq_ad": slice(n_a, 2 * n_a), "v": slice(2 * n_a, 3 * n_a)}
    columns = np.hstack([plan.q_ad, plan.dq_ad, plan.v])
    residual = {}
    for key, cols in blocks.items():
        span = float(np.max(np.ptp(columns[:, cols], axis=0)))
        residual[key] = float(np.max(np.abs(drift[cols])))
        residual[f"{key}_relative"] = residual[key] / span if span > 0.0 else 0.0
        if residual[f"{key}_relative"] > CLOSURE_TOLERANCE:
            raise ValidationError(
                "plan", f"the plan is not periodic with the target's period {period:.6g} s: "
                f"over the last period before {t_switch:g} s its {key} changes by "
                f"{residual[key]:.3g} ({residual[f'{key}_relative']:.0%} of its range)",
                "a plan that returns to itself after a period (plan.dq0 None for a joint that "
                "drifts, a posture for the joints the passive one does not need), within "
                f"{CLOSURE_TOLERANCE:.0%}")
    A_d, B = reference_model(n_a)
    R_inv = np.linalg.inv(weights.M_d)
    P_inf = solution.P_inf
    A_cl = A_d - B @ R_inv @ B.T @ P_inf
    Qbar = np.zeros((2 * n_a, 2 * n_a))
    Qbar[:n_a, :n_a] = weights.Q
    reference = CubicSpline(tau, closed[:, :2 * n_a], axis=0, bc_type="periodic")

    def costate(time: float, s: np.ndarray) -> np.ndarray:
        return -(A_cl.T @ s) + Qbar @ reference(time)  # (21), corrected sign, with P_∞

    def backward(end_value: np.ndarray):
        out = solve_ivp(costate, (period, 0.0), end_value, method="DOP853", t_eval=tau[::-1],
                        rtol=1e-11, atol=1e-12)
        if not out.success:
            raise ModelError(f"the periodic costate (21) integration failed: {out.message}")
        return out.y.T[::-1]

    monodromy = sla.expm(A_cl.T * period)  # s(0) = Φ s(P) for the homogeneous equation
    s_end = np.linalg.solve(np.eye(2 * n_a) - monodromy, backward(np.zeros(2 * n_a))[0])
    s = backward(s_end)
    s[-1] = s[0]
    BtP = B.T @ P_inf
    count = tau.size
    rows = np.hstack([np.tile(BtP[:, :n_a].T.ravel(), (count, 1)),
                      np.tile(BtP[:, n_a:].T.ravel(), (count, 1)), s @ B, closed])
    k = int(round((t_switch - solution.t[0]) / solution.step))
    finite = {"Kd": solution.K_d[k].T.ravel(), "Cd": solution.C_d[k].T.ravel(),
              "F_eta": solution.F_eta[k]}
    periodic = {"Kd": rows[0, :n_a * n_a], "Cd": rows[0, n_a * n_a:2 * n_a * n_a],
                "F_eta": rows[0, 2 * n_a * n_a:2 * n_a * n_a + n_a]}
    jump = {key: float(np.max(np.abs(periodic[key] - finite[key]))) for key in finite}
    return Continuation("periodic", t_switch, k_switch, float(period), source, tau, rows,
                        residual, jump)


def periodic_costate_check(solution: FiniteHorizonLqr, continuation: Continuation,
                           periods: int = 6) -> float:
    """A second method for the periodic costate: (21) with ``P_∞`` integrated backward over
    ``periods`` periods of the closed plan from ``s = 0`` (DOP853), whose last period converges
    to the periodic solution as ``exp(-λ_min · periods · P)``. Returns the largest difference of
    ``F_η = Bᵀ s`` from the continuation's table, relative to the table's largest ``|F_η|``
    (0 for a held continuation)."""
    if continuation.kind != "periodic":
        return 0.0
    weights = solution.weights
    n_a = weights.n_a
    period, tau, rows = continuation.period, continuation.tau, continuation.rows
    A_d, B = reference_model(n_a)
    A_cl = A_d - B @ np.linalg.inv(weights.M_d) @ B.T @ solution.P_inf
    first = 2 * n_a * n_a + n_a
    plan = rows[:, first:first + 2 * n_a]
    F_eta = rows[:, 2 * n_a * n_a:first]
    Qbar = np.zeros((2 * n_a, 2 * n_a))
    Qbar[:n_a, :n_a] = weights.Q
    reference = CubicSpline(tau, plan, axis=0, bc_type="periodic")

    def costate(time: float, s: np.ndarray) -> np.ndarray:
        return -(A_cl.T @ s) + Qbar @ reference(time % period)

    out = solve_ivp(costate, (periods * period, 0.0), np.zeros(2 * n_a), method="DOP853",
                    t_eval=tau[::-1], rtol=1e-11, atol=1e-12)
    if not out.success:
        raise ModelError(f"the periodic costate's second method failed: {out.message}")
    second = out.y.T[::-1] @ B
    return float(np.max(np.abs(second - F_eta)) / max(float(np.max(np.abs(F_eta))), 1e-300))
