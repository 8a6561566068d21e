"""Stage 'plan' — the passive-joint target and the nominal plan of the actuated joints
(paper Section V, eqs. (43)–(46), with the readings of docs/method.md).

The passive joint obeys (43); with ``φ = [q_b, q̇_b]``, ``ϕ = [q_ad, q̇_ad]`` and
``v = q̈_ad`` (correction (43)–(44)),

    φ̇_1 = φ_2,   φ̇_2 = f(φ, ϕ, v) = -M_b⁻¹ (M_ba v + C_b φ_2 + g_b + C_ba ϕ_2).

The reference model (45) is ``φ̈_m = f_m = -k1 (φ_1m - q_bd) - k2 (φ_2m - q̇_bd) + q̈_bd`` and
the ideal ``v*`` of (46) solves ``f(φ, ϕ, v*) = f_m(q_bd, q̇_bd, φ)``. For one actuated joint
``v* = -(M_b f_m + C_b φ_2 + g_b + C_ba ϕ_2) / M_ba``; for several, the minimum-norm solution
``v* = -M_baᵀ (M_b f_m + …) / (M_ba M_baᵀ)`` is adopted (the paper leaves the choice open).
With several actuated joints a design may also give a *posture*: a home position for some of
them, held by a PD acceleration ``v_0`` projected onto the null space of ``M_ba``,
``v* = v_0 + M_baᵀ (r - M_ba v_0) / (M_ba M_baᵀ)``; it still solves (46) exactly (``M_ba v* = r``)
and keeps the joints the passive one does not need from drifting (a SCARA's elbow, say).

The nominal plan (a reading where the paper is silent, docs/method.md) simulates the nominal, noise-free
robot with ``q̈_a = v*`` from the design's initial state; the LQR is then solved for the planned
``q̄_ad(t)``. A plan on which the coupling ``M_ba`` falls below 1 % of its initial size or changes sign is
rejected, by a terminal event of the simulation (correction (50)–(52): ``V_2`` needs
``M_b⁻¹ M_ba > 0``).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from . import validate
from .errors import ModelError, ValidationError
from .evaluate import buffered
from .partition import Partition

_FUNCTIONS = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log,
              "sqrt": ca.sqrt, "tanh": ca.tanh, "atan": ca.atan, "fabs": ca.fabs}
_CONSTANTS = {"pi": np.pi}
COUPLING_FLOOR = 1e-2
MAX_EXPRESSION_CHARS = 2000  # of a target expression's text
MAX_EXPRESSION_NODES = 400  # of its syntax tree: numbers, names, operations and calls
MAX_EXPRESSION_DEPTH = 40  # nesting of its syntax tree


def parse_expression(text: str, name: str = "plan.q_bd") -> ca.SX:
    """A scalar expression of ``t`` (``+ - * / **``, numbers, ``pi``, sin, cos, tan, exp, log,
    sqrt, tanh, atan, fabs) as CasADi SX in the symbol ``t`` (derivatives are then exact)."""
    valid = "an expression of t such as 'pi/30*sin(t)' using + - * / **, numbers, pi, " \
            + ", ".join(sorted(_FUNCTIONS))
    if not isinstance(text, str):
        raise ValidationError(name, f"{text!r} is not a string", valid)
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ValidationError(name, f"{text[:24]!r}... has {len(text)} characters",
                              f"an expression of at most {MAX_EXPRESSION_CHARS} characters")
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError):  # ValueError: a NUL byte
        raise ValidationError(name, f"{text!r} is not a valid expression", valid) from None
    except (RecursionError, MemoryError):
        raise ValidationError(name, f"{text[:24]!r}... is nested too deeply to parse",
                              f"at most {MAX_EXPRESSION_DEPTH} levels of nesting") from None
    _check_size(name, tree)
    t = ca.SX.sym("t")

    def number(node: ast.Constant) -> ca.SX:
        try:
            value = float(node.value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise ValidationError(name, f"the constant {ast.unparse(node)[:24]!r} in {text!r} "
                                  "is not a finite double", "constants within ±1.8e308")
        return ca.SX(value)

    def build(node: ast.AST) -> ca.SX:
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return number(node)
        if isinstance(node, ast.Name):
            if node.id == "t":
                return t
            if node.id in _CONSTANTS:
                return ca.SX(_CONSTANTS[node.id])
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            inner = build(node.operand)
            return -inner if isinstance(node.op, ast.USub) else inner
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
                   ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
                   ast.Pow: lambda a, b: a ** b}
            if type(node.op) in ops:
                return ops[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCTIONS and len(node.args) == 1 and not node.keywords:
            return _FUNCTIONS[node.func.id](build(node.args[0]))
        raise ValidationError(name, f"{text!r} uses {ast.unparse(node)!r}", valid)

    return t, build(tree)


def _check_size(name: str, tree: ast.AST) -> None:
    """Refuse a syntax tree with more than ``MAX_EXPRESSION_NODES`` nodes or nested deeper than
    ``MAX_EXPRESSION_DEPTH`` (iteratively: a recursive walk would overflow on the trees it
    must refuse)."""
    count, stack = 0, [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, (ast.expr_context, ast.operator, ast.unaryop)):
            continue
        count += 1
        if depth > MAX_EXPRESSION_DEPTH or count > MAX_EXPRESSION_NODES:
            problem = (f"is nested deeper than {MAX_EXPRESSION_DEPTH}"
                       if depth > MAX_EXPRESSION_DEPTH else
                       f"has more than {MAX_EXPRESSION_NODES} terms")
            raise ValidationError(name, problem,
                                  f"an expression of at most {MAX_EXPRESSION_NODES} terms nested "
                                  f"at most {MAX_EXPRESSION_DEPTH} deep")
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def check_target_values(target: "PassiveTarget", t: np.ndarray, name: str = "plan.q_bd") -> None:
    """Refuse a target whose ``q_bd``, ``q̇_bd`` or ``q̈_bd`` is not finite somewhere on the grid
    ``t`` (``log(t)`` at 0, ``1/(t-1)``, ``10**400``), naming the first time."""
    values = np.vstack([np.array(v).ravel()
                        for v in target.function().map(len(t))(t.reshape(1, -1))])
    bad = ~np.all(np.isfinite(values), axis=0)
    if bad.any():
        k = int(np.argmax(bad))
        which = [label for label, v in zip(("q_bd", "dq_bd/dt", "d2q_bd/dt2"), values[:, k])
                 if not np.isfinite(v)]
        raise ValidationError(name, f"{target.text!r}: {', '.join(which)} is not finite at "
                              f"t = {t[k]:g} s", "an expression finite, with finite first and "
                              "second derivatives, over the whole horizon [t0, tf]")


@dataclass(frozen=True)
class Posture:
    """The null-space posture of the generator (several actuated joints only).

    ``v_0,i = -kp (q_a,i - home_i) - kd q̇_a,i`` for every actuated joint ``i`` whose ``home_i`` is
    given (``None``: that joint gets no posture term); ``kp`` in 1/s², ``kd`` in 1/s.
    """

    home: tuple
    kp: float
    kd: float

    def v_0(self, q_a: ca.SX, dq_a: ca.SX) -> ca.SX:
        """The posture acceleration ``v_0`` (before the projection of (46)).

        Parameters
        ----------
        q_a, dq_a : SX ((n-1)×1)
            Actuated positions and velocities.

        Returns
        -------
        SX ((n-1)×1)
            ``-kp (q_a,i - home_i) - kd q̇_a,i`` where ``home_i`` is given, else 0.
        """
        terms = [0.0 if h is None else -self.kp * (q_a[i] - h) - self.kd * dq_a[i]
                 for i, h in enumerate(self.home)]
        return ca.vertcat(*terms)

    def as_dict(self) -> dict:
        return {"home": list(self.home), "kp": self.kp, "kd": self.kd,
                "law": "v_0 = -kp (q_a - home) - kd dq_a, projected on the null space of M_ba"}


def make_posture(value: object, n_a: int) -> Posture | None:
    """Validate ``plan.posture = {"home": [...], "kp": .., "kd": ..}`` (``None``: no posture)."""
    if value is None:
        return None
    options = validate.check_options("plan.posture", value, ("home", "kp", "kd"))
    if n_a < 2:
        raise ValidationError("plan.posture", "is given for a robot with one actuated joint",
                              "no posture: with one actuated joint (46) fixes v* completely")
    for key in ("home", "kp", "kd"):
        if key not in options:
            raise ValidationError(f"plan.posture.{key}", "is missing",
                                  "home (n-1 values or None), kp > 0 (1/s²), kd > 0 (1/s)")
    home = options["home"]
    if isinstance(home, (str, bytes)) or not hasattr(home, "__len__") or len(home) != n_a:
        raise ValidationError("plan.posture.home", f"{home!r}",
                              f"{n_a} entries, one per actuated joint (a number or None)")
    values = tuple(None if h is None else validate.check_real(f"plan.posture.home[{i}]", h)
                   for i, h in enumerate(home))
    if all(h is None for h in values):
        raise ValidationError("plan.posture.home", "holds no joint", "at least one number")
    if all(h is not None for h in values):
        raise ValidationError("plan.posture.home", "holds every actuated joint",
                              "None for at least one joint (the null space of M_ba has "
                              f"dimension {n_a - 1}, so holding all {n_a} fights (46))")
    return Posture(values, validate.check_positive("plan.posture.kp", options["kp"], "1/s²"),
                   validate.check_positive("plan.posture.kd", options["kd"], "1/s"))


@dataclass(frozen=True, eq=False)
class PassiveTarget:
    """``q_bd(t)`` and its exact derivatives, with the reference-model gains of (45) and the
    optional null-space posture of the generator."""

    text: str
    k1: float
    k2: float
    t: ca.SX
    q_bd: ca.SX
    dq_bd: ca.SX
    ddq_bd: ca.SX
    posture: Posture | None = None

    def function(self) -> ca.Function:
        return ca.Function("passive_target", [self.t], [self.q_bd, self.dq_bd, self.ddq_bd],
                           ["t"], ["q_bd", "dq_bd", "ddq_bd"])


def make_target(text: str, k1: float, k2: float, posture: Posture | None = None) -> PassiveTarget:
    """Validate ``q_bd(t)`` (text) and the gains ``k1, k2 > 0`` of (45)."""
    t, q_bd = parse_expression(text)
    k1 = validate.check_positive("plan.k1", k1, "1/s²")
    k2 = validate.check_positive("plan.k2", k2, "1/s")
    dq_bd = ca.jacobian(q_bd, t)
    ddq_bd = ca.jacobian(dq_bd, t)
    return PassiveTarget(text, k1, k2, t, q_bd, dq_bd, ddq_bd, posture)


@dataclass(frozen=True, eq=False)
class IdealGenerator:
    """``v*(q, dq, t)`` of (46) as SX, with ``f_m`` of (45) and ``f`` of (44)."""

    partition: Partition
    target: PassiveTarget
    v_star: ca.SX
    f_m: ca.SX
    t: ca.SX

    def function(self) -> ca.Function:
        d = self.partition.dynamics
        return ca.Function("v_star", [d.q, d.dq, self.t], [self.v_star, self.f_m],
                           ["q", "dq", "t"], ["v_star", "f_m"])


def v_star_expression(part: Partition, target: PassiveTarget, q_bd, dq_bd, ddq_bd
                      ) -> tuple[ca.SX, ca.SX]:
    """``v*`` of (46) and ``f_m`` of (45) in the robot's ``(q, q̇)`` for given target values
    (symbols or expressions) ``q_bd, q̇_bd, q̈_bd``; ``target`` gives ``k1, k2`` and the posture."""
    d = part.dynamics
    n_a = part.n_a
    phi_1, phi_2 = d.q[n_a], d.dq[n_a]
    f_m = -target.k1 * (phi_1 - q_bd) - target.k2 * (phi_2 - dq_bd) + ddq_bd  # (45)
    # f(φ, ϕ, v) = f_m  ⇔  M_ba v = -(M_b f_m + C_b φ_2 + g_b + C_ba ϕ_2)   (correction (44))
    rhs = -(part.M_b * f_m + part.C_b * phi_2 + part.g_b + part.C_ba @ d.dq[:n_a])
    if target.posture is None:
        v_star = part.M_ba.T * rhs / ca.dot(part.M_ba, part.M_ba)  # (46), minimum norm
    else:
        v_0 = target.posture.v_0(d.q[:n_a], d.dq[:n_a])
        # (46) with the posture in the null space of M_ba: M_ba v* = rhs still holds exactly
        v_star = v_0 + part.M_ba.T * (rhs - part.M_ba @ v_0) / ca.dot(part.M_ba, part.M_ba)
    return v_star, f_m


def ideal_generator(part: Partition, target: PassiveTarget) -> IdealGenerator:
    """``v*`` solving ``f(φ, ϕ, v*) = f_m`` (46) on the symbolic model."""
    v_star, f_m = v_star_expression(part, target, target.q_bd, target.dq_bd, target.ddq_bd)
    return IdealGenerator(part, target, v_star, f_m, target.t)


@dataclass(frozen=True)
class Plan:
    """The nominal plan on a uniform grid.

    Attributes
    ----------
    t : (N,)
    q_ad, dq_ad, v : (N, n-1)
        Planned actuated positions, velocities and accelerations ``v = q̈_ad``.
    q_b, dq_b, q_bd : (N,)
        Passive joint along the plan, and its target.
    coupling : (N,)
        ``M_b⁻¹ M_ba`` (its norm for several actuated joints) along the plan.
    """

    t: np.ndarray
    q_ad: np.ndarray
    dq_ad: np.ndarray
    v: np.ndarray
    q_b: np.ndarray
    dq_b: np.ndarray
    q_bd: np.ndarray
    coupling: np.ndarray

    @property
    def q0(self) -> np.ndarray:
        """The plan's initial positions ``[q_a(t0); q_b(t0)]``."""
        return np.append(self.q_ad[0], self.q_b[0])

    @property
    def dq0(self) -> np.ndarray:
        """The plan's initial velocities (with the free entries the plan chose)."""
        return np.append(self.dq_ad[0], self.dq_b[0])

    def qbar_d(self) -> np.ndarray:
        """``q̄_d = [q_ad; q̇_ad]`` at every node, shape (N, 2(n-1))."""
        return np.hstack([self.q_ad, self.dq_ad])


def _closed_loop(generator: IdealGenerator):
    """``rhs(t, x)`` of the nominal noise-free robot under ``q̈_a = v*``, the ``v*`` Function
    and the coupling ``M_b⁻¹ M_ba`` as a Function of ``q``."""
    part = generator.partition
    d = part.dynamics
    n, n_a = d.n, part.n_a
    fv = generator.function()
    coupling_fn = ca.Function("coupling", [d.q], [part.M_ba / part.M_b])
    v_sym = ca.SX.sym("v", n_a)
    f_expr = -(part.M_ba @ v_sym + part.C_b * d.dq[n_a] + part.g_b
               + part.C_ba @ d.dq[:n_a]) / part.M_b  # (44), docs/method.md
    f_fn = ca.Function("f_44", [d.q, d.dq, v_sym], [f_expr])
    v_call, f_call = buffered(fv), buffered(f_fn)  # the same evaluations, ~50x less overhead

    def rhs(time: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:n], x[n:]
        v = v_call(q, dq, time)[0]
        ddq_b = f_call(q, dq, v)[0]
        return np.concatenate([dq, v, ddq_b])

    return rhs, fv, coupling_fn


def _simulate(generator: IdealGenerator, q0: np.ndarray, dq0: np.ndarray, t: np.ndarray,
              rtol: float):
    """The nominal plan's ODE solution on ``t`` (DOP853), stopped where the coupling is lost."""
    part = generator.partition
    d = part.dynamics
    n, n_a = d.n, part.n_a
    rhs, _, coupling_fn = _closed_loop(generator)
    coupling_call = buffered(coupling_fn)
    initial = np.array(coupling_fn(q0)).ravel()
    if np.linalg.norm(initial) == 0.0:
        raise ModelError(f"plan.q0: the passive joint {d.robot.joint_names[-1]!r} has no "
                         f"coupling M_ba at the initial configuration {q0.tolist()}; start where "
                         "the actuated joints can accelerate it")

    def coupling_lost(_time: float, x: np.ndarray) -> float:
        """Crosses zero when |M_b⁻¹ M_ba| falls below COUPLING_FLOOR of its initial value or, for
        one actuated joint, when it changes sign (correction (50)-(52))."""
        value = coupling_call(x[:n])[0]
        sign = 1.0 if n_a > 1 else float(np.sign(value[0]) * np.sign(initial[0]))
        return sign * float(np.linalg.norm(value)) - COUPLING_FLOOR * float(np.linalg.norm(initial))

    coupling_lost.terminal = True
    solution = solve_ivp(rhs, (float(t[0]), float(t[-1])), np.concatenate([q0, dq0]),
                         method="DOP853", t_eval=t, rtol=rtol, atol=1e-12, events=coupling_lost)
    if solution.status == 1:
        when = float(solution.t_events[0][0])
        q_b = float(solution.y_events[0][0][n_a])
        raise ModelError(
            f"plan: the coupling M_b⁻¹ M_ba of passive joint {d.robot.joint_names[-1]!r} falls "
            f"below {COUPLING_FLOOR:g} of its initial value at t = {when:.3f} s (q_b = "
            f"{q_b:.3f}): the generator law (50) needs it bounded away from zero with a fixed "
            "sign (correction (50)-(52)). Choose a target q_bd(t) that keeps the passive joint where "
            "it is coupled.")
    if not solution.success:
        raise ModelError(f"the nominal plan simulation failed: {solution.message}")
    return solution


SEARCH_NODES = 400  # grid points of the drift-free velocity's least squares
SEARCH_RTOL = 1e-9


def drift_free_velocity(generator: IdealGenerator, q0: np.ndarray, dq0: tuple,
                        t: np.ndarray) -> np.ndarray:
    """The plan's initial velocity with its free entries (``None``) chosen so that those
    actuated joints do not drift: least squares of their velocities ``q̇_a,i(t)`` over the
    horizon (scipy ``least_squares``, Levenberg-Marquardt); for a joint whose dynamics do not
    depend on its own velocity this makes its mean velocity zero. The
    paper leaves the initial state free ("each bounded initial condition"). For a joint whose
    dynamics do not depend on its own position and velocity (the cart),
    ``q̇_a(t) = q̇_a(0) + Ẋ(t)`` and the choice is ``q̇_a(0) = -mean(Ẋ)``: the joint returns to its
    start over the horizon, where any other ``q̇_a(0)`` leaves it travelling at the difference."""
    free = [i for i, value in enumerate(dq0) if value is None]
    given = np.array([0.0 if value is None else float(value) for value in dq0])
    if not free:
        return given
    nodes = t[np.unique(np.linspace(0, len(t) - 1, min(len(t), SEARCH_NODES)).astype(int))]

    def velocity(u: np.ndarray) -> np.ndarray:
        out = given.copy()
        out[free] = u
        return out

    def residual(u: np.ndarray) -> np.ndarray:
        try:
            x = _simulate(generator, q0, velocity(u), nodes, SEARCH_RTOL).y.T
        except ModelError as error:
            raise ModelError(f"plan.dq0: searching the drift-free initial velocity, the trial "
                             f"velocity {velocity(u).tolist()} failed: {error}") from None
        return x[:, [len(q0) + i for i in free]].ravel() / np.sqrt(len(nodes))

    # first guess: the mean velocity of the plan started at rest, cancelled
    rest = _simulate(generator, q0, velocity(np.zeros(len(free))), nodes, SEARCH_RTOL).y.T
    guess = -np.mean(rest[:, [len(q0) + i for i in free]], axis=0)
    result = least_squares(residual, guess, method="lm", xtol=1e-12, ftol=1e-12)
    if not result.success:
        raise ModelError(f"plan.dq0: no drift-free initial velocity found ({result.message})")
    return velocity(result.x)


def nominal_plan(generator: IdealGenerator, q0: np.ndarray, dq0: np.ndarray,
                 t: np.ndarray) -> Plan:
    """Simulate the nominal noise-free robot under ``q̈_a = v*`` (DOP853, rtol 1e-11)."""
    part = generator.partition
    d = part.dynamics
    n, n_a = d.n, part.n_a
    q0 = validate.check_array("plan.q0", q0, (n,))
    dq0 = validate.check_array("plan.dq0", dq0, (n,))
    _, fv, coupling_fn = _closed_loop(generator)
    x = _simulate(generator, q0, dq0, t, 1e-11).y.T
    q, dq = x[:, :n], x[:, n:]
    v_call, coupling_call = buffered(fv), buffered(coupling_fn)
    v = np.array([v_call(qk, dqk, tk)[0] for qk, dqk, tk in zip(q, dq, t)])
    coupling = np.array([coupling_call(qk)[0] for qk in q])
    target = buffered(generator.target.function())
    q_bd = np.array([target(tk)[0][0] for tk in t])
    return Plan(t, q[:, :n_a], dq[:, :n_a], v, q[:, n_a], dq[:, n_a], q_bd,
                coupling[:, 0] if n_a == 1 else np.linalg.norm(coupling, axis=1))


def rig_start(plan: Plan, dq0: tuple) -> np.ndarray:
    """Where a run on the rig starts, ``[q; q̇]``: the plan's initial state, at rest in the
    velocities the plan chose (``dq0`` entries ``None``, :func:`drift_free_velocity`). The
    controller, started from this measurement
    (:meth:`~pjnn_sym.controller.Controller.start_state`), takes those joints to the plan through
    its outer loop."""
    chosen = np.array([v is None for v in dq0])
    return np.concatenate([plan.q0, np.where(chosen, 0.0, plan.dq0)])

