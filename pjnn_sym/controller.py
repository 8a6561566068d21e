"""Stage 'honn': the online controller as a discrete-time system (paper IV-B and V).

One call per control period ``dt``: ``controller_step(xc, x, t) -> (xc_next, tau_a)``. The
controller state ``xc`` holds, in this order (see :attr:`Controller.layout`):

``q_m, dq_m``
    the reference model (13)–(14), ``q̈_m = M_d⁻¹(-K_d(t) q_m - C_d(t) q̇_m + r_m)``;
``q_ad, dq_ad``
    the passive-joint generator state ``ϕ = [q_ad, q̇_ad]`` of (44), ``ϕ̈ = v̂`` (47);
``q_bm, dq_bm``
    the passive reference model ``φ_m`` of (45);
``W_K, W_L, W_T, W_G, W_v``
    the HONN weights of (32) and (47), each block stored ``W[(i·cols + j)·l + k]`` for gain entry
    ``(i, j)`` and neuron ``k`` (``W_G``, ``W_v``: ``W[i·l + k]``).

Within a period, with the measurement ``x = [q; q̇]`` and ``t``:

1. the tables give ``K_d, C_d, F_η`` (22) and the plan ``q_ad^p, q̇_ad^p, v^p`` at ``t``;
2. ``v̂ = Ŵ_vᵀ S_v(z)`` (47), ``z = [q_bd, q̇_bd, q̈_bd, q_b, q̇_b, q_ad, q̇_ad]`` (``q̈_bd`` added
   to the paper's ``z``, since ``f_m`` of (45) contains it);
3. ``r_m = -F_η + K_d δq_ad + C_d δq̇_ad + M_d δv`` with ``δ = online - plan`` (the reading of
   the online reference model, docs/method.md);
4. ``e = q̄_a - q̄_m`` (33), ``ρ = eᵀ P_m e``, ``b = Bᵀ P_m e``;
5. ``τ_r = -[k_r ρ + k_3 (‖B‖‖P_m‖‖e‖)²] sat(b/φ) - k_2 b`` (37, in its dimension-consistent
   form; ``sgn`` instead of ``sat`` on request);
6. ``τ_a = K̂ q̄_a + L̂ q̄_b + T̂ r_m + Ĝ + τ_r`` (32), clipped to the actuator limits;
7. the laws are integrated over the period, with the inputs held: explicit Euler for the weight
   laws (36) and (50); the three second-order models are double integrators driven by an
   acceleration held over the period, advanced exactly for it
   (``p⁺ = p + dt·ṗ + dt²/2·a``, ``ṗ⁺ = ṗ + dt·a``), as a robot under a held force moves.

The options that depart from the paper, each described with its reason and measurement in
docs/method.md (section 4) and docs/adaptation.md, docs/rail.md: anti-windup (the laws of a
saturating actuator hold their weights), the bound ``±a_max`` on ``v̂``
(``ControllerConfig.accel_limit``), the σ-modification toward the initial weights and the radial
projection onto ``‖Ŵ - Ŵ_0‖ <= R`` (``sigma``, ``radius``), the ``"deviation"`` regressors and
the ``"gradient"`` law, and the outer loop that leans the passive target to keep the actuated
joints near the plan (``outer_loop``, :func:`outer_lean_gain`, :func:`settling_velocity`).
``k_3 = None`` takes the reading ``k_3 = 6 m̄ 𝓕²`` with ``𝓕 = max ‖𝓢 Σ‖`` and
``m̄ = max ‖𝓜⁻¹‖`` over the operating region. (50) assumes ``M_b⁻¹ M_ba,i > 0``; a coupling of
fixed negative sign flips the law, by the sign of the nominal coupling at the plan's start.

With ``mode="model"`` the same controller uses the ideal gains (26)–(27) and ``v*`` (46) of a
given (true) model instead of the networks, no robust term and no weights: the ideal
model-based peer of the tracking study.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from . import validate
from .errors import ModelError, ValidationError
from .evaluate import buffered
from .ledger import quantized, rounded
from .gains import ideal_gains
from .honn import Basis, Fit, blockwise, fit_weights, make_basis
from .lqr import FiniteHorizonLqr, lyapunov
from .partition import Partition
from .continuation import Continuation, continued_table
from .plan import Plan, v_star_expression
from .supervisor import RailGuard, guarded_lean, rail_guard, rail_options

if TYPE_CHECKING:
    from .design import Design, Reference
    from .dynamics import Dynamics
    from .stages import Mechanics, ReferenceDesign

CONTROLLER_OPTIONS = ("dt", "noise", "order", "order_v", "inputs", "inputs_v", "init", "gamma",
                      "sigma", "sigma_v", "k_r", "k2", "k3", "boundary", "robust", "Q_m", "Q_W",
                      "margin", "samples", "radius", "radius_floor", "regressors", "law",
                      "outer_loop", "accel_limit")
OUTER_LOOP_OPTIONS = ("omega", "zeta", "max_lean", "predict", "rail")
REGRESSORS = ("state", "deviation")
LAWS = ("paper", "gradient")
GAMMA_KEYS = ("K", "L", "T", "G", "v")
MAX_MARGIN = 10.0
MAX_ORDER = 6  # HONN order: at 6 a network of 6 inputs has 924 basis terms
MAX_SAMPLES = 200_000  # fit states: a (samples x neurons) matrix of the least squares
MAX_FIT_BYTES = 4 * 2 ** 30  # estimated memory of the offline fits
STEP_LIMIT = 0.2  # dt · |λ|max of the fastest mode; explicit Euler is accurate well below 1
SCALE_FACTOR = 2.0  # basis input scale c_j = 2 max|z_j| over the region: tanh stays near-linear


@dataclass(frozen=True)
class ControllerConfig:
    """The controller options of a design (``make_design(..., controller=...)``).

    Parameters
    ----------
    dt : float
        Control period (s); also the plant stepper's step.
    noise : tuple of float
        Diffusion gain per joint (N/√s or N·m/√s): the generalised-force noise ``Σ dW``.
    order, order_v : int
        HONN order of the gain networks (K, L, T, G) and of the generator network.
    inputs, inputs_v : tuple of str or None
        Basis inputs (names from :meth:`Controller.candidates`); ``None`` selects the inputs the
        nominal ideal gains (resp. ``v*``) depend on, found symbolically.
    init : {"fit", "zero"}
        Initial weights: least squares to the nominal ideal gains and ``v*``, or zero (paper).
    gamma : dict
        Adaptation gains ``Γ = γ I`` of (36) (``K, L, T, G``) and (50) (``v``), >= 0 (0 switches
        a law off).
    sigma, sigma_v : float
        σ-modification of (36) and of (50) (1/s per unit γ).
    k_r, k2, k3 : float
        Robust-term gains of (37); ``k3=None`` takes ``6 m̄ 𝓕²`` over the operating region.
    boundary : float
        Width φ of the boundary layer of ``sat(Bᵀ P_m e / φ)``.
    robust : {"sat", "sgn"}
    Q_m, Q_W : arrays
        SPD right-hand sides of (35) and of the ``P_W`` equation of (51).
    margin : float
        The operating region of the fit: the plan's range widened by ``margin`` of its span on
        each side (at least 0.1 in positions and 0.5 in velocities).
    samples : int
        Sample points of the least-squares fit.
    radius, radius_floor : float
        The projection that bounds every weight block: after each period
        ``‖Ŵ - Ŵ_0‖ <= R = radius · max(‖Ŵ_0‖, radius_floor)`` (radial projection onto the ball).
    law : {"paper", "gradient"}
        The rate of (36): the paper's ``-Γ S (eᵀ P_m e)(Bᵀ P_m e) ⊗ regressor`` (cubic in ``e``),
        or without the factor ``eᵀ P_m e`` (linear in ``e``; a deviation from the paper). The
        gradient law needs its own ``Γ``: on the cart-pendulum 1e3-1e4 (1e6, right for the
        cubic law, makes the force chatter at its limit).
    outer_loop : dict or None
        ``omega`` (1/s), ``zeta`` (default 1) and ``max_lean`` (rad or m of the passive joint,
        default 0.1) of the outer loop that keeps the actuated joints near the plan, and
        ``predict`` (default False): add to ``δq̇_a`` the change the passive joint's settling will
        make (:func:`settling_velocity`), so the loop acts before the cart has moved (module
        docstring); ``None``: none (the paper).
    accel_limit : "auto", None or tuple of float
        The bound of the generator's acceleration ``v̂`` (module docstring): ``"auto"`` derives it
        from the actuator limits (none without them), ``None`` leaves ``v̂`` unbounded.
    regressors : {"state", "deviation"}
        What ``K̂`` and ``T̂`` multiply in (32) and in their laws (36). ``"state"`` is the paper:
        ``K̂ q̄_a + T̂ r_m``. ``"deviation"`` (a deviation from the paper) is
        ``K̂ [q_a - q_m; q̇_a] + T̂ (r_m - K_d q_m)``: for the ideal gains the two are the same
        force (the position columns of (26) are ``K_1 = -T K_d``, so ``K_1 q_m = -T K_d q_m``),
        but the deviation's regressors stay bounded while the actuated joints travel, so the
        rail position cannot enter the gains or the rates of their laws.
    """

    dt: float
    noise: tuple
    order: int = 2
    order_v: int = 2
    inputs: tuple | None = None
    inputs_v: tuple | None = None
    init: str = "fit"
    gamma: Mapping = field(default_factory=lambda: {k: 1.0 for k in GAMMA_KEYS})
    sigma: float = 0.1
    sigma_v: float = 0.1
    k_r: float = 1.0
    k2: float = 10.0
    k3: float | None = None
    boundary: float = 0.05
    robust: str = "sat"
    Q_m: np.ndarray | None = None
    Q_W: np.ndarray | None = None
    margin: float = 0.5
    samples: int = 4000
    radius: float = 1.0
    radius_floor: float = 100.0
    regressors: str = "state"
    law: str = "paper"
    outer_loop: Mapping | None = None
    accel_limit: str | tuple | None = "auto"

    def as_dict(self) -> dict:
        return {"dt": self.dt, "noise": list(self.noise), "order": self.order,
                "order_v": self.order_v, "init": self.init, "gamma": dict(self.gamma),
                "sigma": self.sigma, "sigma_v": self.sigma_v, "k_r": self.k_r, "k2": self.k2,
                "k3": self.k3, "boundary": self.boundary, "robust": self.robust,
                "Q_m": np.asarray(self.Q_m).tolist(), "Q_W": np.asarray(self.Q_W).tolist(),
                "margin": self.margin, "samples": self.samples, "radius": self.radius,
                "radius_floor": self.radius_floor, "regressors": self.regressors,
                "law": self.law,
                "outer_loop": None if self.outer_loop is None else dict(self.outer_loop),
                "accel_limit": self.accel_limit if not isinstance(self.accel_limit, tuple)
                else list(self.accel_limit)}


def make_controller_config(n: int, options: Mapping) -> ControllerConfig:
    """Validate the ``controller`` options of a design with ``n`` joints."""
    options = validate.check_options("controller", options, CONTROLLER_OPTIONS)
    if "dt" not in options:
        raise ValidationError("controller.dt", "is missing", "the control period in s, e.g. 0.001")
    n_a = n - 1
    dt = validate.check_positive("controller.dt", options["dt"], "s")
    noise = validate.check_gains("controller.noise", options.get("noise", np.zeros(n)), n,
                                 "N/√s or N·m/√s")
    orders = {}
    for key in ("order", "order_v"):
        value = options.get(key, 2)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                or not 0 <= value <= MAX_ORDER:
            raise ValidationError(f"controller.{key}", f"{value!r}",
                                  f"an integer in [0, {MAX_ORDER}] (the basis grows as "
                                  "C(inputs + order, order))")
        orders[key] = int(value)
    init = validate.check_choice("controller.init", options.get("init", "fit"), ("fit", "zero"))
    robust = validate.check_choice("controller.robust", options.get("robust", "sat"),
                                   ("sat", "sgn"))
    regressors = validate.check_choice("controller.regressors",
                                       options.get("regressors", "state"), REGRESSORS)
    law = validate.check_choice("controller.law", options.get("law", "paper"), LAWS)
    gamma = validate.check_options("controller.gamma", options.get("gamma", {}), GAMMA_KEYS)
    gamma = {k: validate.check_real(f"controller.gamma.{k}", gamma.get(k, 1.0)) for k in GAMMA_KEYS}
    for k, value in gamma.items():
        if value < 0:
            raise ValidationError(f"controller.gamma.{k}", f"{value!r}",
                                  "a value >= 0 (0 switches the law off)")
    scalars = {}
    for key, default, positive in (("sigma", 0.1, False), ("sigma_v", 0.1, False),
                                   ("k_r", 1.0, False), ("k2", 10.0, False),
                                   ("boundary", 0.05, True), ("margin", 0.5, False),
                                   ("radius", 1.0, True), ("radius_floor", 100.0, True)):
        value = validate.check_real(f"controller.{key}", options.get(key, default))
        if value < 0 or (positive and value == 0):
            raise ValidationError(f"controller.{key}", f"{value!r}",
                                  "a value > 0" if positive else "a value >= 0")
        if key == "margin" and value > MAX_MARGIN:
            raise ValidationError("controller.margin", f"{value!r} widens the fit region "
                                  "beyond any use", f"a value in [0, {MAX_MARGIN:g}]")
        scalars[key] = value
    k3 = options.get("k3")
    if k3 is not None:
        k3 = validate.check_real("controller.k3", k3)
        if k3 < 0:
            raise ValidationError("controller.k3", f"{k3!r}", "a value >= 0, or None for 6 m̄ 𝓕²")
    Q_m = validate.check_spd("controller.Q_m", options.get("Q_m", np.eye(2 * n_a)), 2 * n_a)
    Q_W = validate.check_spd("controller.Q_W", options.get("Q_W", np.eye(2)), 2)
    samples = options.get("samples", 4000)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) \
            or not 100 <= samples <= MAX_SAMPLES:
        raise ValidationError("controller.samples", f"{samples!r}",
                              f"an integer in [100, {MAX_SAMPLES}] (fit states of the networks)")
    inputs = {}
    for key in ("inputs", "inputs_v"):
        value = options.get(key)
        if value is not None:
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value) \
                    or len(set(value)) != len(value) or not value:
                raise ValidationError(f"controller.{key}", f"{value!r}",
                                      "None (automatic) or a list of distinct input names")
            value = tuple(value)
        inputs[key] = value
    return ControllerConfig(dt=dt, noise=tuple(noise.tolist()), init=init, robust=robust,
                            regressors=regressors, law=law,
                            outer_loop=_outer_loop(options.get("outer_loop")),
                            accel_limit=_accel_limit(options.get("accel_limit", "auto"), n_a),
                            gamma=gamma, k3=k3, Q_m=Q_m, Q_W=Q_W, samples=int(samples),
                            **orders, **inputs, **scalars)


def _accel_limit(value: object, n_a: int) -> str | tuple | None:
    """``controller.accel_limit``: ``"auto"`` (from the actuator limits), ``None`` (no clip) or
    one bound > 0 per actuated joint (m/s² or rad/s²)."""
    if value is None or (isinstance(value, str) and value == "auto"):
        return value
    valid = f'"auto", None, or {n_a} accelerations > 0 (m/s² or rad/s²), one per actuated joint'
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n_a:
        raise ValidationError("controller.accel_limit", f"{value!r}", valid)
    return tuple(validate.check_positive(f"controller.accel_limit[{i}]", v, "m/s² or rad/s²")
                 for i, v in enumerate(value))


def accel_bound(config: "ControllerConfig", effort: tuple | None, part: Partition,
                q0: np.ndarray) -> np.ndarray | None:
    """The bound ``a_max`` of the generator's acceleration ``v̂``: with ``accel_limit="auto"``
    and actuator limits ``effort``, ``a_max,i = τ_max,i / M_a,ii`` at the plan's start ``q0``,
    the acceleration actuator ``i`` gives its joint while carrying the rest of the robot;
    ``None``: no bound."""
    if config.accel_limit is None:
        return None
    if isinstance(config.accel_limit, tuple):
        return np.array(config.accel_limit)
    if effort is None:
        return None
    M_a = part.evaluate(q0, np.zeros(part.dynamics.n))["M_a"]
    return np.asarray(effort) / np.diag(np.atleast_2d(M_a))


def _outer_loop(value: object) -> dict | None:
    """Validate ``controller.outer_loop = {"omega": .., "zeta": .., "max_lean": ..}`` (``None``:
    no outer loop)."""
    if value is None:
        return None
    options = validate.check_options("controller.outer_loop", value, OUTER_LOOP_OPTIONS)
    if "omega" not in options:
        raise ValidationError("controller.outer_loop.omega", "is missing",
                              "the outer loop's natural frequency in 1/s, e.g. 0.5")
    max_lean = validate.check_positive("controller.outer_loop.max_lean",
                                       options.get("max_lean", 0.1),
                                       "rad (or m) of the passive joint")
    return {"omega": validate.check_positive("controller.outer_loop.omega", options["omega"],
                                             "1/s"),
            "zeta": validate.check_positive("controller.outer_loop.zeta",
                                            options.get("zeta", 1.0), "(damping ratio)"),
            "max_lean": max_lean,
            "predict": validate.check_bool("controller.outer_loop.predict",
                                           options.get("predict", False)),
            "rail": rail_options(options.get("rail"), max_lean)}


@dataclass(frozen=True)
class Block:
    """One block of the controller state: name, offset and length in ``xc``."""

    name: str
    offset: int
    length: int
    doc: str

    def as_dict(self) -> dict:
        return {"name": self.name, "offset": self.offset, "length": self.length, "doc": self.doc}


@dataclass(frozen=True, eq=False)
class Controller:
    """The designed online controller.

    Attributes
    ----------
    step : casadi.Function
        ``(xc, x, t) -> (xc_next, tau_a)``, one control period.
    monitor : casadi.Function
        ``(xc, x, t) -> signals`` (named in :attr:`signal_names`), the quantities of the same
        period for plots and tests.
    init : casadi.Function
        ``() -> xc``, the initial controller state :attr:`xc0` (before a start).
    start : casadi.Function
        ``(x) -> xc``: the state a run starts from at the first measurement ``x``
        (:meth:`start_state`): the one to step from.
    a_max : array or None
        The bound of the generator's acceleration ``v̂`` (:func:`accel_bound`); None: unbounded.
    rail : RailGuard or None
        The rail supervisor of the outer loop's lean (:mod:`pjnn_sym.supervisor`); None: none.
    """

    mode: str
    config: ControllerConfig
    layout: tuple
    xc0: np.ndarray
    basis: Basis | None
    basis_v: Basis | None
    fits: dict
    P_m: np.ndarray
    P_W: np.ndarray
    A_m: np.ndarray
    m_bar: float
    k3: float
    coupling_sign: np.ndarray
    region: dict
    t_end: float
    step: ca.Function
    monitor: ca.Function
    init: ca.Function
    signal_names: tuple
    start: ca.Function
    a_max: np.ndarray | None = None
    rail: RailGuard | None = None

    @property
    def nxc(self) -> int:
        """The length of the controller state ``xc``."""
        return int(self.xc0.size)

    def block(self, name: str) -> Block:
        """The block ``name`` of ``xc`` (see :attr:`layout`)."""
        return _block(self.layout, name)

    def start_state(self, x: np.ndarray) -> np.ndarray:
        """The controller state for a run that starts from the measurement ``x = [q; q̇]``: the
        initial state :attr:`xc0` with the reference model (13) and the generator (44) at the
        measured actuated positions and velocities, so the matching error starts at zero (a
        bumpless start; the passive reference model (45) stays at the plan's start). A rig that
        starts at rest on a plan whose initial velocity the plan chose (the cart) is then taken
        to the plan by the outer loop, instead of by a matching error of that whole velocity
        (measured: with :attr:`xc0` and the cart at rest the pole fell on 6 of 6 paths)."""
        n_a = self.block("q_m").length
        n = n_a + 1
        x = validate.check_array("x", x, (2 * n,))
        xc = self.xc0.copy()
        for pos, vel in (("q_m", "dq_m"), ("q_ad", "dq_ad")):
            xc[self.block(pos).offset:][:n_a] = x[:n_a]
            xc[self.block(vel).offset:][:n_a] = x[n:n + n_a]
        return xc


def candidates(part: Partition) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names of the possible basis inputs.

    Returns
    -------
    state : tuple of str
        The gain networks' candidates: ``q_<joint>``, ``dq_<joint>`` (the measured state).
    generator : tuple of str
        The generator's: ``q_bd, dq_bd, ddq_bd``, the passive joint's ``q_<j>, dq_<j>`` and the
        generator state ``q_ad_<j>, dq_ad_<j>`` of each actuated joint (the paper's ``z`` of (46)
        with ``q̈_bd``).
    """
    names = part.dynamics.robot.joint_names
    state = tuple(f"q_{j}" for j in names) + tuple(f"dq_{j}" for j in names)
    generator = ("q_bd", "dq_bd", "ddq_bd", f"q_{names[-1]}", f"dq_{names[-1]}") \
        + tuple(f"q_ad_{j}" for j in names[:-1]) + tuple(f"dq_ad_{j}" for j in names[:-1])
    return state, generator


def _generator_symbols(part: Partition, target) -> tuple[ca.SX, ca.SX]:
    """``z`` (all generator candidates) as symbols and ``v*`` of (46) as an expression of them:
    the actuated joints enter through the generator state ``ϕ`` as in the paper's ``z``."""
    d = part.dynamics
    n_a = part.n_a
    z = ca.SX.sym("z", 5 + 2 * n_a)
    v_star, _ = v_star_expression(part, target, z[0], z[1], z[2])
    q_sub = ca.vertcat(z[5:5 + n_a], z[3])
    dq_sub = ca.vertcat(z[5 + n_a:], z[4])
    return z, ca.substitute(v_star, ca.vertcat(d.q, d.dq), ca.vertcat(q_sub, dq_sub))


def reference_table(name: str, solution: FiniteHorizonLqr, plan: Plan,
                    continuation: Continuation) -> tuple[ca.Function, tuple[tuple[str, int], ...]]:
    """``t -> [vec K_d, vec C_d, F_η, q_ad^p, q̇_ad^p, v^p]`` by linear interpolation of the LQR
    tables (22) and the plan on their grid up to the switch time ``t_s``, and of the
    continuation past it (:mod:`pjnn_sym.continuation`: the periodic steady-state table at
    ``(t - t_s) mod P``, or the values at ``t_s`` held); ``t`` clamped below at ``t0``; with the
    column blocks ``(name, length)``. Built once, by the reference stage
    (:attr:`pjnn_sym.stages.ReferenceDesign.table`)."""
    n_a = solution.weights.n_a
    count = len(solution.t)
    columns = (("Kd", n_a * n_a), ("Cd", n_a * n_a), ("F_eta", n_a), ("q_ad", n_a),
               ("dq_ad", n_a), ("v", n_a))
    rows = np.hstack([solution.K_d.transpose(0, 2, 1).reshape(count, -1),
                      solution.C_d.transpose(0, 2, 1).reshape(count, -1), solution.F_eta,
                      plan.q_ad, plan.dq_ad, plan.v])
    periodic = None if continuation.kind == "hold" else \
        quantized(continuation.rows, axis=0, name="reference.continuation")
    return continued_table(f"{name}_reference", solution.t,
                           quantized(rows, axis=0, name="reference.table"), continuation,
                           periodic), columns


def _split(vector, blocks):
    out, offset = {}, 0
    for name, length in blocks:
        out[name] = vector[offset:offset + length]
        offset += length
    return out


def _fastest_mode(d: Dynamics, plan: Plan, A_m: np.ndarray, A_W: np.ndarray,
                  config: ControllerConfig, P_m: np.ndarray, m_bar: float) -> tuple[float, str]:
    """The largest |λ| among the reference model, the passive reference model, the nominal
    robot linearised (unforced) at the plan's start, the matching-error loop closed by the
    ``k_2`` term of (37) (``A_m - m̄ k_2 B Bᵀ P_m``) and the σ-modification leaks ``σ Γ``."""
    n = d.n
    x = ca.vertcat(d.q, d.dq)
    f = ca.vertcat(d.dq, ca.substitute(d.ddq, d.tau_a, ca.DM.zeros(n - 1)))
    jac = ca.Function("linearised", [x], [ca.jacobian(f, x)])
    x0 = np.concatenate([plan.q0, plan.dq0])
    modes = {"the reference model A_m of (14)": A_m, "A_W of (51)": A_W,
             "the robot linearised at the plan's start": np.array(jac(x0))}
    if config.k2 > 0:
        modes["the matching-error loop of k2 in (37)"] = matching_loop(A_m, P_m, m_bar, config.k2)
    worst = max(((float(np.max(np.abs(np.linalg.eigvals(A)))), label)
                 for label, A in modes.items()))
    leak = config.sigma * max(config.gamma[k] for k in GAMMA_KEYS[:4])
    worst = max(worst, (leak, "the leak sigma*gamma of (36)"),
                (config.sigma_v * config.gamma["v"], "the leak sigma_v*gamma_v of (50)"))
    return worst


def matching_loop(A_m: np.ndarray, P_m: np.ndarray, m_bar: float, k2: float) -> np.ndarray:
    """``A_m - m̄ k_2 B Bᵀ P_m``: the matching error's dynamics closed by the ``k_2`` term of
    (37) at the worst inertia ``m̄``, ``B = [0; I]`` (12)."""
    n_a = A_m.shape[0] // 2
    B = np.vstack([np.zeros((n_a, n_a)), np.eye(n_a)])
    return A_m - m_bar * k2 * B @ B.T @ P_m


def _dependencies(expr: ca.SX, variables: ca.SX, names: tuple, samples: np.ndarray,
                  rtol: float = 1e-9) -> tuple:
    """The variables ``expr`` depends on: its Jacobian at 64 sample points is not negligible
    (numeric, so a symbol that cancels, e.g. a cart position in ``x - x``, is not selected)."""
    jac = ca.Function("dependency", [variables], [ca.jacobian(expr, variables)])
    peak = np.zeros(len(names))
    for point in samples[:64]:
        peak = np.maximum(peak, np.max(np.abs(np.array(jac(point))), axis=0))
    return tuple(nm for nm, p in zip(names, peak) if p > rtol * max(peak.max(), 1e-300))


def _box(columns: np.ndarray, position: np.ndarray, margin: float) -> np.ndarray:
    """``[lo; hi]`` of each column, widened by ``margin`` of its span (at least 0.1 for
    positions, 0.5 for velocities) on each side."""
    lo, hi = columns.min(axis=0), columns.max(axis=0)
    floor = np.where(position, 0.1, 0.5)
    widen = np.maximum(margin * (hi - lo), floor)
    return np.vstack([lo - widen, hi + widen])


def design_controller(design: Design, mechanics: Mechanics, reference: ReferenceDesign,
                      config: ControllerConfig, mode: str = "honn",
                      model: Partition | None = None, seed: int = 5) -> Controller:
    """Design the online controller on the results of the model and reference stages.

    Parameters
    ----------
    design : Design
        The design (its name, reference specification and actuator limits are used).
    mechanics : pjnn_sym.stages.Mechanics
        The nominal model stage (dynamics, partition).
    reference : pjnn_sym.stages.ReferenceDesign
        The reference stage (plan, LQR tables, the reference table).
    config : ControllerConfig
    mode : {"honn", "model"}
        The HONN controller (32)/(47), or the ideal model-based peer built on ``model``.
    model : Partition, optional
        With ``mode="model"``: the model whose ideal gains (26)–(27) and ``v*`` are used.
    seed : int
        Seed of the fit's sample points (the fit is deterministic for a seed).
    """
    if reference is None or design.reference is None:
        raise ValidationError("design.controller", "needs the reference design",
                              "lqr= and plan= in make_design")
    mode = validate.check_choice("mode", mode, ("honn", "model"))
    if mode == "model" and model is None:
        raise ValidationError("model", "is missing", "the Partition whose ideal gains are used")
    part = mechanics.partition
    d = mechanics.dynamics
    name = design.name
    n, n_a = d.n, part.n_a
    ref = design.reference
    target = ref.target
    Md = ref.weights.M_d
    P_inf = reference.lqr.P_inf
    Kd_inf, Cd_inf = P_inf[n_a:, :n_a], P_inf[n_a:, n_a:]  # (22) at steady state: Bᵀ P∞
    A_m = np.block([[np.zeros((n_a, n_a)), np.eye(n_a)],
                    [-np.linalg.solve(Md, Kd_inf), -np.linalg.solve(Md, Cd_inf)]])  # (14)
    P_m = quantized(lyapunov(A_m, config.Q_m, "A_m"), name="controller.P_m")  # (35), for the steady-state gains of the table
    A_W = np.array([[0.0, 1.0], [-target.k1, -target.k2]])  # (51)
    P_W = quantized(lyapunov(A_W, config.Q_W, "A_W"), name="controller.P_W")
    # the operating region: the plan's range, widened (module docstring of ControllerConfig)
    plan = reference.plan
    state_names, generator_names = candidates(part)
    tfun = buffered(target.function())
    tq = np.array([np.concatenate(tfun(tk)) for tk in plan.t])
    states = np.column_stack([plan.q_ad, plan.q_b, plan.dq_ad, plan.dq_b])
    zs = np.column_stack([tq, plan.q_b, plan.dq_b, plan.q_ad, plan.dq_ad])
    position = np.array([True] * n + [False] * n)
    position_v = np.array([True, False, False, True, False] + [True] * n_a + [False] * n_a)
    lo, hi = quantized(_box(states, position, config.margin), axis=0, name="controller.region")
    lo_v, hi_v = quantized(_box(zs, position_v, config.margin), axis=0,
                           name="controller.region_v")
    rng = np.random.default_rng(seed)
    x_samples = rng.uniform(lo, hi, (config.samples, 2 * n))
    z_samples = rng.uniform(lo_v, hi_v, (config.samples, zs.shape[1]))
    region = {"state": dict(zip(state_names, zip(lo.tolist(), hi.tolist()))),
              "generator": dict(zip(generator_names, zip(lo_v.tolist(), hi_v.tolist())))}

    # nominal ideal gains at the steady-state LQR gains, and v* of (46) in z
    gains = ideal_gains(part)
    xs = ca.vertcat(d.q, d.dq)
    numeric = [ca.substitute(g, ca.vertcat(ca.vec(gains.M_d), ca.vec(gains.K_d),
                                           ca.vec(gains.C_d)),
                             ca.DM(np.concatenate([Md.ravel("F"), Kd_inf.ravel("F"),
                                                   Cd_inf.ravel("F")])))
               for g in (gains.K, gains.L, gains.T, gains.G)]
    gain_vector = ca.vertcat(*[ca.vec(g) for g in numeric])
    z_sym, v_star_z = _generator_symbols(part, target)
    calM = ca.Function("calM", [xs], [part.calM])
    # m̄ = max ‖𝓜⁻¹‖ = max 1/λ_min(𝓜) over the region (𝓜 = S_b is SPD)
    m_bar = max(1.0 / float(np.min(np.linalg.eigvalsh(np.array(calM(x)))))
                for x in x_samples[:200])
    fastest, label = _fastest_mode(d, plan, A_m, A_W, config, P_m, m_bar)
    if config.dt * fastest > STEP_LIMIT:
        raise ValidationError("controller.dt", f"{config.dt:g} s is too coarse: {label} has a "
                              f"mode of {fastest:.4g} 1/s (dt·|λ| = {config.dt * fastest:.3g})",
                              f"dt <= {STEP_LIMIT / fastest:.3g} s (dt·|λ| <= {STEP_LIMIT})")
    if config.k3 is None:
        Sigma = np.diag(config.noise)
        calS = ca.Function("calS", [xs], [part.calS])
        F_bound = max(float(np.linalg.norm(np.array(calS(x)) @ Sigma, 2)) for x in x_samples[:200])
        k3 = float(rounded(6.0 * m_bar * F_bound ** 2, name="controller.k3"))  # (37): k_3 >= 6 m̄ 𝓕²
    else:
        k3 = config.k3
    coupling = ca.Function("coupling", [d.q], [part.M_ba / part.M_b])
    coupling_sign = np.sign(np.array(coupling(np.array(ref.q0))).ravel())
    coupling_sign[coupling_sign == 0] = 1.0

    basis = basis_v = None
    fits: dict[str, Fit] = {}
    if mode == "honn":
        inputs = config.inputs or _dependencies(gain_vector, xs, state_names, x_samples)
        inputs_v = config.inputs_v or _dependencies(v_star_z, z_sym, generator_names, z_samples)
        for field_name, chosen, known in (("controller.inputs", inputs, state_names),
                                          ("controller.inputs_v", inputs_v, generator_names)):
            unknown = [c for c in chosen if c not in known]
            if unknown:
                raise ValidationError(field_name, f"unknown inputs {unknown}",
                                      f"names among {list(known)}")
        pick = [state_names.index(c) for c in inputs]
        pick_v = [generator_names.index(c) for c in inputs_v]
        scale = rounded(SCALE_FACTOR * np.maximum(np.abs(lo[pick]), np.abs(hi[pick])),
                        name="controller.scale")
        scale_v = rounded(SCALE_FACTOR * np.maximum(np.abs(lo_v[pick_v]), np.abs(hi_v[pick_v])),
                          name="controller.scale_v")
        basis = make_basis(inputs, scale, config.order, "controller", "order")
        basis_v = make_basis(inputs_v, scale_v, config.order_v, "controller", "order_v")
        # the fits hold S (samples x neurons) three times (S, its stacked copy, lstsq's work)
        need = 8 * 3 * config.samples * max(basis.size, basis_v.size) + 8 * config.samples * (
            gain_vector.numel() + 4 * n)
        if config.init == "fit" and need > MAX_FIT_BYTES:
            raise ValidationError("controller.samples", f"{config.samples} fit states on "
                                  f"{max(basis.size, basis_v.size)} neurons need about "
                                  f"{need / 2 ** 30:.1f} GiB",
                                  f"at most {MAX_FIT_BYTES / 2 ** 30:g} GiB: fewer samples, a "
                                  "lower order or fewer inputs")
        gain_fn = ca.Function("gains_nominal", [xs], [gain_vector]).map(config.samples)
        v_fn = ca.Function("v_star_z", [z_sym], [v_star_z]).map(config.samples)
        gain_values = np.array(gain_fn(x_samples.T)).T  # (N, entries)
        v_values = np.array(v_fn(z_samples.T)).T
        if not (np.all(np.isfinite(gain_values)) and np.all(np.isfinite(v_values))):
            raise ModelError(f"design {name!r}: the nominal ideal gains or v* are not finite on "
                             "the operating region (coupling lost?)")
        if config.init == "fit":  # zero weights (the paper's start) need no fit
            fits["gains"] = fit_weights(basis, x_samples[:, pick], gain_values)
            fits["v"] = fit_weights(basis_v, z_samples[:, pick_v], v_values)

    return _assemble(design, part, reference, config, mode, model, basis, basis_v, fits, P_m,
                     P_W, A_m, m_bar, k3, coupling_sign, region)


def _gain_blocks(n_a: int) -> tuple[tuple[str, int, int, str], ...]:
    """The gain networks of (30)–(31): name, rows, cols, what the entries multiply."""
    return (("K", n_a, 2 * n_a, "q̄_a"), ("L", n_a, 2, "q̄_b"), ("T", n_a, n_a, "r_m"),
            ("G", n_a, 1, "1"))


def _stored(fit_weights_: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Fit weights of a block (entries in column-major order, ``(entries, l)``) in the storage
    order ``W[(i·cols + j)·l + k]``."""
    order = [j * rows + i for i in range(rows) for j in range(cols)]
    return fit_weights_[order].ravel()


@dataclass(frozen=True, eq=False)
class _Period:
    """The symbols of one control period: the state blocks ``st``, the table values ``tv`` at
    ``t``, the measurement ``x = [q; q̇]`` and the (leaned) passive target."""

    st: dict
    tv: dict
    q: ca.MX
    dq: ca.MX
    Kd: ca.MX
    Cd: ca.MX
    q_bd: ca.MX
    dq_bd: ca.MX
    ddq_bd: ca.MX
    n_a: int
    qbar_a: ca.MX  # [q_a; q̇_a], one node shared by every use (MX code follows the graph)
    qbar_b: ca.MX  # [q_b; q̇_b]


def _state_layout(n_a: int, plan: Plan, config, mode, basis, basis_v,
                  fits) -> tuple[list, np.ndarray]:
    """The blocks of ``xc`` (name, offset, length, meaning) and its initial value ``xc0``: the
    three second-order models at the plan's start, then (HONN) the weights, fitted or zero."""
    blocks = [("q_m", n_a, "reference model position (13)"),
              ("dq_m", n_a, "reference model velocity (13)"),
              ("q_ad", n_a, "generator position ϕ_1 (44)"),
              ("dq_ad", n_a, "generator velocity ϕ_2 (44)"),
              ("q_bm", 1, "passive reference model φ_1m (45)"),
              ("dq_bm", 1, "passive reference model φ_2m (45)")]
    q0, dq0 = plan.q0, plan.dq0
    initial = [q0[:n_a], dq0[:n_a], q0[:n_a], dq0[:n_a], q0[n_a:], dq0[n_a:]]
    if mode == "honn":
        l, l_v = basis.size, basis_v.size
        offset = 0
        for key, rows, cols, multiplies in _gain_blocks(n_a):
            blocks.append((f"W_{key}", rows * cols * l,
                           f"weights of {key} (30)-(31), {rows}x{cols} entries x {l} neurons, "
                           f"multiplying {multiplies}"))
            if config.init == "fit":
                entries = rows * cols
                initial.append(_stored(fits["gains"].weights[offset:offset + entries], rows, cols))
            else:
                initial.append(np.zeros(rows * cols * l))
            offset += rows * cols
        blocks.append(("W_v", n_a * l_v, f"weights of v (47), {n_a} x {l_v} neurons"))
        initial.append(fits["v"].weights.ravel() if config.init == "fit" else np.zeros(n_a * l_v))
    layout, offset = [], 0
    for block_name, length, doc in blocks:
        layout.append(Block(block_name, offset, length, doc))
        offset += length
    # each block on its own grid (fitted weights span many scales; see ledger.quantized)
    xc0 = np.concatenate([quantized(np.asarray(v, dtype=float).ravel(), name=f"controller.xc0.{block[0]}")
                          for block, v in zip(blocks, initial)])
    return layout, xc0


def _period_symbols(part: Partition, target, q0: np.ndarray, config, layout, columns, xc, x,
                    t, tab, guard: RailGuard | None = None) -> _Period:
    """Split ``xc`` and the table row ``tab``, and lean the passive target by the outer loop
    (within the rail supervisor's bounds, :mod:`pjnn_sym.supervisor`, with ``guard``)."""
    n, n_a = part.dynamics.n, part.n_a
    st = _split(xc, [(blk.name, blk.length) for blk in layout])
    tv = _split(tab, columns)
    Kd, Cd = ca.reshape(tv["Kd"], n_a, n_a), ca.reshape(tv["Cd"], n_a, n_a)
    q_bd, dq_bd, ddq_bd = target.function()(t)
    q, dq = x[:n], x[n:]
    if config.outer_loop is not None:
        dev_dq = dq[:n_a] - tv["dq_ad"]
        if config.outer_loop["predict"]:
            dev_dq = dev_dq + ca.DM(settling_velocity(part, q0, target)) @ ca.vertcat(
                q[n_a] - q_bd, dq[n_a] - dq_bd)
        dev_q = q[:n_a] - tv["q_ad"]
        lean = _lean(config.outer_loop, outer_lean_gain(part, q0), dev_q, dev_dq)
        q_bd = q_bd + guarded_lean(guard, lean, q[:n_a], dev_dq + tv["dq_ad"])
    qbar_a = ca.vertcat(q[:n_a], dq[:n_a])
    qbar_b = ca.vertcat(q[n_a], dq[n_a])
    return _Period(st, tv, q, dq, Kd, Cd, q_bd, dq_bd, ddq_bd, n_a, qbar_a, qbar_b)


def _networks(part: Partition, spec: Reference, mode, model, basis, basis_v, p: _Period, x,
              name) -> tuple:
    """The estimates of (30)–(31) and ``v̂`` of (47) (HONN), or the ideal gains (26)–(27) and
    ``v*`` (46) of ``model`` (mode ``"model"``); with the bases ``S``, ``S_v`` and the weight
    norms. ``spec`` is the design's reference specification (target, ``M_d``)."""
    n_a = p.n_a
    target = spec.target
    z_all = ca.vertcat(p.q_bd, p.dq_bd, p.ddq_bd, p.q[n_a], p.dq[n_a], p.st["q_ad"],
                       p.st["dq_ad"])
    state_names, generator_names = candidates(part)
    norms, S, S_v = [], None, None
    if mode == "honn":
        S_v = _basis_function(f"{name}_basis_v", basis_v)(
            z_all[[generator_names.index(c) for c in basis_v.inputs]])
        v_hat = blockwise(p.st["W_v"], S_v, n_a, 1)  # (47)
        S = _basis_function(f"{name}_basis", basis)(
            x[[state_names.index(c) for c in basis.inputs]])
        estimate = {}
        for key, rows, cols, _ in _gain_blocks(n_a):
            estimate[key] = blockwise(p.st[f"W_{key}"], S, rows, cols)  # (30)-(31)
            norms.append(ca.norm_2(p.st[f"W_{key}"]))
        norms.append(ca.norm_2(p.st["W_v"]))
    else:
        z_sym, v_model = _generator_symbols(model, target)
        v_hat = ca.Function("v_star_model", [z_sym], [v_model])(z_all)  # (46) on the model
        ideal = ideal_gains(model).function()
        Md = spec.weights.M_d
        K, L, T, G = ideal(p.q, p.dq, ca.DM(Md), p.Kd, p.Cd)  # (26)-(27) on the model
        estimate = {"K": K, "L": L, "T": T, "G": G}
        norms = [ca.MX(0.0)] * 5
    return v_hat, estimate, norms, S, S_v


def _bounded_generator(a_max: np.ndarray | None, plan: Plan, joint_names: tuple, v_hat, name):
    """``v̂`` clipped to ``±a_max`` (:func:`accel_bound`); raises if the plan itself needs more."""
    if a_max is None:
        return v_hat
    need = np.max(np.abs(plan.v), axis=0)
    if np.any(need > a_max):
        i = int(np.argmax(need / a_max))
        raise ModelError(f"design {name!r}: the plan accelerates actuated joint "
                         f"{joint_names[i]!r} by up to {need[i]:.4g}, beyond the "
                         f"{a_max[i]:.4g} its actuator limit gives (controller.accel_limit); "
                         "raise limits.effort, slow the target, or set accel_limit=None")
    # the generator asks only for what the actuators can give (see the module docstring)
    return ca.fmin(ca.fmax(v_hat, -ca.DM(a_max)), ca.DM(a_max))


def _robust_term(config, mode, e, rho, bvec, P_m, k3, n_a):
    """``τ_r`` of (37) (zero for the model-based peer)."""
    if mode != "honn":
        return ca.MX.zeros(n_a)
    norm_P = float(rounded(np.linalg.norm(P_m, 2), name="controller.norm_P_m"))
    direction = ca.sign(bvec) if config.robust == "sgn" \
        else ca.fmin(ca.fmax(bvec / config.boundary, -1.0), 1.0)
    # (37), dimension-consistent: τ_r = -[k_r eᵀP_m e + k_3 (‖B‖‖P_m‖‖e‖)²] sat(Bᵀ P_m e/φ) - k_2 Bᵀ P_m e
    return -(config.k_r * rho + k3 * (norm_P * ca.norm_2(e)) ** 2) * direction \
        - config.k2 * bvec


def _models_step(spec: Reference, dt, p: _Period, r_m, v_hat) -> dict:
    """One period of the three second-order models (13)–(14), (44), (45), exact for the
    acceleration held over the period (``spec``: the design's reference specification)."""
    target = spec.target
    Md = spec.weights.M_d
    st = p.st
    nxt = {}
    Md_inv = ca.DM(quantized(np.linalg.inv(Md), name="controller.Md_inv"))
    ddq_m = Md_inv @ (-p.Kd @ st["q_m"] - p.Cd @ st["dq_m"] + r_m)  # (13)-(14)
    f_m = -target.k1 * (st["q_bm"] - p.q_bd) - target.k2 * (st["dq_bm"] - p.dq_bd) \
        + p.ddq_bd  # (45)
    for pos, vel, acc in (("q_m", "dq_m", ddq_m), ("q_ad", "dq_ad", v_hat),  # (44): ϕ̈ = v
                          ("q_bm", "dq_bm", f_m)):
        nxt[pos] = st[pos] + dt * st[vel] + (0.5 * dt * dt) * acc
        nxt[vel] = st[vel] + dt * acc
    return nxt


def _weight_laws(config, layout, xc0, p: _Period, S, S_v, bvec, rho, regress, phi_tilde, P_W,
                 coupling_sign, free) -> dict:
    """One period of the weight laws (36) and (50), with their σ-leaks, anti-windup and
    projection."""
    dt, n_a = config.dt, p.n_a
    st, nxt = p.st, {}
    gamma, sigma = config.gamma, config.sigma
    multipliers = {"K": regress["K"], "L": p.qbar_b, "T": regress["T"], "G": ca.MX.ones(1)}
    for key, rows, cols, _ in _gain_blocks(n_a):
        blk = _block(layout, f"W_{key}")
        W0 = ca.DM(xc0[blk.offset:blk.offset + blk.length])
        c = ca.vertcat(*[bvec[i] * multipliers[key][j] for i in range(rows)
                         for j in range(cols)]) * (rho if config.law == "paper" else 1.0)
        # (36) (W_G without q̄_b, docs/method.md; law "gradient": without eᵀP_m e) with the
        # σ-modification toward Ŵ_0, one Euler
        # period as the step of W - Ŵ_0 (_law_step); row i holds while actuator i saturates
        hold = None if free is None else ca.vec(ca.repmat(free.T, cols * S.numel(), 1))
        offset = _law_step(st[f"W_{key}"] - W0, dt * sigma * gamma[key],
                           ca.vec(S @ (-dt * gamma[key] * c).T), hold)
        nxt[f"W_{key}"] = _project_offset(offset, W0, config, f"W_{key}")
    blk = _block(layout, "W_v")
    W0_v = ca.DM(xc0[blk.offset:blk.offset + blk.length])
    drive = ca.dot(phi_tilde, ca.DM(P_W[:, 1]))  # φ̃ᵀ P_W [0 1]ᵀ
    # (50) with its σ_v leak, one Euler period, as the step of W_v - Ŵ_v0 (as above); it
    # holds while any actuator saturates
    offset_v = _law_step(st["W_v"] - W0_v, dt * config.sigma_v * gamma["v"],
                         ca.vec(S_v @ (dt * gamma["v"] * ca.DM(coupling_sign) * drive).T),
                         None if free is None else ca.mmin(free))
    nxt["W_v"] = _project_offset(offset_v, W0_v, config, "W_v")
    return nxt


def _assemble(design: Design, part: Partition, reference: ReferenceDesign, config, mode, model,
              basis, basis_v, fits, P_m, P_W, A_m, m_bar, k3, coupling_sign,
              region) -> Controller:
    """The controller's Functions from its parts: the state layout, the period's symbols, the
    networks, the reference model input ``r_m``, the robust term, the control law (32) with
    the actuator limits, and one period of the models and the weight laws."""
    name, spec, plan = design.name, design.reference, reference.plan
    n, n_a = part.dynamics.n, part.n_a
    Md = spec.weights.M_d
    layout, xc0 = _state_layout(n_a, plan, config, mode, basis, basis_v, fits)
    nxc = xc0.size
    table, columns = reference.table, reference.table_columns
    ncols = sum(length for _, length in columns)
    # The core is an MX graph: the weight laws act on whole blocks (generated as loops over the
    # weights, so the C grows with the number of blocks, not of weights), the bases and the
    # model's expressions are SX functions called from it (generated unrolled)
    xc = ca.MX.sym("xc", nxc)
    x = ca.MX.sym("x", 2 * n)
    t = ca.MX.sym("t")
    tab = ca.MX.sym("tab", ncols)
    guard = rail_guard_of(design, config, part, reference)
    p = _period_symbols(part, spec.target, plan.q0, config, layout, columns, xc, x, t, tab, guard)
    st, tv = p.st, p.tv
    v_hat, estimate, norms, S, S_v = _networks(part, spec, mode, model, basis, basis_v, p, x,
                                               name)
    a_max = accel_bound(config, design.limits.effort, part, plan.q0)
    v_hat = _bounded_generator(a_max, plan, design.robot.joint_names, v_hat, name)
    delta_q = st["q_ad"] - tv["q_ad"]
    delta_dq = st["dq_ad"] - tv["dq_ad"]
    delta_v = v_hat - tv["v"]
    r_m = -tv["F_eta"] + p.Kd @ delta_q + p.Cd @ delta_dq + ca.DM(Md) @ delta_v  # docs/method.md
    e = p.qbar_a - ca.vertcat(st["q_m"], st["dq_m"])  # (33)
    Pe = ca.DM(P_m) @ e
    rho = ca.dot(e, Pe)  # eᵀ P_m e
    bvec = Pe[n_a:]  # Bᵀ P_m e, B = [0; I] (12)
    tau_r = _robust_term(config, mode, e, rho, bvec, P_m, k3, n_a)
    if config.regressors == "deviation" and mode == "honn":
        # K_1 q_a + T r_m = K_1 (q_a - q_m) + T (r_m - K_d q_m), since K_1 = -T K_d (26)
        regress = {"K": ca.vertcat(p.q[:n_a] - st["q_m"], p.dq[:n_a]),
                   "T": r_m - p.Kd @ st["q_m"]}
    else:
        regress = {"K": p.qbar_a, "T": r_m}
    tau = estimate["K"] @ regress["K"] + estimate["L"] @ p.qbar_b \
        + estimate["T"] @ regress["T"] + estimate["G"] + tau_r  # (32) (the model's gains: (23))
    tau, free = saturate(tau, design.limits.effort)
    nxt = _models_step(spec, config.dt, p, r_m, v_hat)  # module docstring, item 7
    phi_tilde = ca.vertcat(p.q[n_a] - st["q_bm"], p.dq[n_a] - st["dq_bm"])  # (49): φ̃ = φ - φ_m
    if mode == "honn":
        nxt.update(_weight_laws(config, layout, xc0, p, S, S_v, bvec, rho, regress, phi_tilde,
                                P_W, coupling_sign, free))
    xc_next = ca.vertcat(*[nxt[blk.name] for blk in layout])
    signals = (("e", e), ("rho", rho), ("v_hat", v_hat), ("r_m", r_m), ("tau_r", tau_r),
               ("phi_tilde", phi_tilde), ("q_bd", p.q_bd), ("weight_norms", ca.vertcat(*norms)),
               ("tau_a", tau))
    core = ca.Function(f"{name}_controller_core", [xc, x, t, tab],
                       [xc_next, tau, ca.vertcat(*[s for _, s in signals])],
                       ["xc", "x", "t", "tab"], ["xc_next", "tau_a", "signals"])
    signal_names = []
    for label, expr in signals:
        size = expr.numel()
        signal_names += [label] if size == 1 else [f"{label}[{i}]" for i in range(size)]
    mxc, mx, mt = ca.MX.sym("xc", nxc), ca.MX.sym("x", 2 * n), ca.MX.sym("t")
    out = core(mxc, mx, reference.continuation.effective_time(mt), table(mt))
    step = ca.Function(f"{name}_controller_step", [mxc, mx, mt], [out[0], out[1]],
                       ["xc", "x", "t"], ["xc_next", "tau_a"])
    monitor = ca.Function(f"{name}_controller_monitor", [mxc, mx, mt], [out[2]],
                          ["xc", "x", "t"], ["signals"])
    expanded = step.expand(step.name(), {})
    if expanded.n_instructions() <= EXPAND_LIMIT:
        # small controllers run fastest as straight-line SX code (measured on the cart-pendulum:
        # 1.0 µs per period as MX, 0.45 µs expanded); large ones keep the loops of the MX core
        step = expanded
        monitor = monitor.expand(monitor.name(), {})
    init = ca.Function(f"{name}_controller_init", [], [ca.MX(ca.DM(xc0))], [], ["xc"])
    start = _start_function(name, layout, xc0, n, n_a)
    return Controller(mode, config, tuple(layout), xc0, basis, basis_v, fits, P_m, P_W, A_m,
                      m_bar, k3, coupling_sign, region, usable_end(reference.lqr), step, monitor,
                      init, tuple(signal_names), start, a_max, guard)


def rail_guard_of(design: Design, config: ControllerConfig, part: Partition,
                  reference: ReferenceDesign) -> RailGuard | None:
    """The rail supervisor of the outer loop of ``config`` (:func:`pjnn_sym.supervisor.rail_guard`),
    or ``None`` without ``controller.outer_loop.rail``."""
    outer = config.outer_loop
    if outer is None or outer["rail"] is None:
        return None
    plan = reference.plan
    return rail_guard(outer["rail"], design.limits.position, outer_lean_gain(part, plan.q0),
                      plan.q_ad, plan.v, design.robot.joint_names)


def _start_function(name: str, layout, xc0: np.ndarray, n: int, n_a: int) -> ca.Function:
    """``x -> xc``: :attr:`Controller.xc0` with the reference model (13) and the generator (44)
    at the measured actuated positions and velocities (:meth:`Controller.start_state`)."""
    x = ca.MX.sym("x", 2 * n)
    measured = {"q_m": x[:n_a], "q_ad": x[:n_a], "dq_m": x[n:n + n_a], "dq_ad": x[n:n + n_a]}
    parts = [measured[blk.name] if blk.name in measured
             else ca.MX(ca.DM(xc0[blk.offset:blk.offset + blk.length])) for blk in layout]
    return ca.Function(f"{name}_controller_start", [x], [ca.vertcat(*parts)], ["x"], ["xc"])


def _passive_row(part: Partition, q0: np.ndarray) -> tuple[float, np.ndarray, float]:
    """``∂g_b/∂q_b``, ``M_ba`` and ``M_b`` of the passive row (10) at ``q0`` (at rest)."""
    d = part.dynamics
    slope = float(ca.Function("dg_b", [d.q], [ca.jacobian(part.g_b, d.q[part.n_a])])(q0))
    values = part.evaluate(q0, np.zeros(d.n))
    return slope, values["M_ba"].ravel(), float(values["M_b"].item())


def outer_lean_gain(part: Partition, q0: np.ndarray) -> np.ndarray:
    """``-M_ba / (∂g_b/∂q_b)`` at ``q0``: the lean ``λ`` of the passive joint that, held, makes
    the actuated joints accelerate by ``a`` is ``λ = gain · a`` (the passive row (10) at rest,
    ``M_ba q̈_a + (∂g_b/∂q_b) λ = 0``). Raises if gravity does not act on the passive joint."""
    slope, M_ba, _ = _passive_row(part, q0)
    scale = max(float(np.linalg.norm(M_ba)), 1e-300)
    if abs(slope) < 1e-9 * scale:
        raise ValidationError("controller.outer_loop", "needs gravity acting on the passive "
                              f"joint at the plan's start (∂g_b/∂q_b = {slope:.3g})",
                              "no outer loop: a lean of the passive joint cannot move the "
                              "actuated joints here")
    return rounded(-M_ba / slope, name="controller.lean_gain")


def settling_velocity(part: Partition, q0: np.ndarray, target) -> np.ndarray:
    """``V`` ((n-1)×2) with ``Δq̇_a = V [δq_b; δq̇_b]``: the change of the actuated velocities
    while the passive joint settles from ``δq_b, δq̇_b`` under (45), from the passive row (10)
    linearised at ``q0`` and integrated to the end of the settling:
    ``M_ba Δq̇_a = M_b δq̇_b - (∂g_b/∂q_b) (k2 δq_b + δq̇_b)/k1`` (minimum norm)."""
    slope, M_ba, M_b = _passive_row(part, q0)
    k1, k2 = target.k1, target.k2
    row = np.array([-slope * k2 / k1, M_b - slope / k1])
    return rounded(np.outer(M_ba / float(M_ba @ M_ba), row), name="controller.settling_velocity")


def _lean(options: Mapping, gain: np.ndarray, dev_q, dev_dq):
    """The outer loop's lean ``λ = clip(gain · a, ±max_lean)``, ``a = -ω² δq_a - 2ζω δq̇_a``
    with ``δ`` the actuated joints' departure from the plan."""
    omega, zeta = options["omega"], options["zeta"]
    a = -(omega * omega) * dev_q - (2.0 * zeta * omega) * dev_dq
    lam = ca.dot(ca.DM(gain), a)
    return ca.fmin(ca.fmax(lam, -options["max_lean"]), options["max_lean"])


EXPAND_LIMIT = 20000  # SX instructions up to which the controller is generated unrolled


def _law_step(offset, leak: float, drive, hold=None):
    """One explicit Euler period of a weight law written for ``W - Ŵ_0``:
    ``W + dt(-σΓ(W - Ŵ_0) + ẇ) - Ŵ_0 = (1 - dt σΓ)(W - Ŵ_0) + dt ẇ`` with ``leak = dt σΓ`` and
    ``drive = dt ẇ``; where the 0/1 ``hold`` is 0 the weights keep their value (anti-windup)."""
    if hold is None:
        return (1.0 - leak) * offset + drive if leak else offset + drive
    return ((1.0 - leak * hold) * offset if leak else offset) + hold * drive


def saturate(tau, limit: tuple | None):
    """The actuator limit: ``clip(τ, -τ_max, τ_max)`` and the 0/1 vector of the actuators that
    are not saturated (``|τ_i| <= τ_max,i``), or ``(τ, None)`` without a limit."""
    if limit is None:
        return tau, None
    bound = ca.DM(list(limit))
    return ca.fmin(ca.fmax(tau, -bound), bound), ca.le(ca.fabs(tau), bound)


def _basis_function(name: str, basis: Basis) -> ca.Function:
    """``S(z)`` as an SX Function (called from the MX core, generated as its own C function)."""
    z = ca.SX.sym("z", len(basis.inputs))
    return ca.Function(name, [z], [basis.expression(z)], ["z"], ["S"])


def _project_offset(offset, W0: ca.DM, config: ControllerConfig, name: str):
    """``W_0 + offset`` projected radially onto ``‖W - W_0‖ <= R`` (ControllerConfig.radius):
    the guard that keeps the weights bounded whatever the measurements (the σ-modification
    alone does not bound the cubic laws (36) under large errors)."""
    R = float(rounded(config.radius * max(float(np.linalg.norm(np.array(W0))),
                                          config.radius_floor), name=f"controller.radius.{name}"))
    size = ca.norm_2(offset)
    return W0 + offset * (R / ca.fmax(size, R))


STEADY_TOLERANCE = 1e-3  # relative departure of [K_d, C_d](t) from the CARE gains


def usable_end(lqr) -> float:
    """The end of the time range the controller is designed for: the last time, rounded down to
    0.1 s, up to which the tabulated ``[K_d, C_d]`` stay within :data:`STEADY_TOLERANCE` of their
    CARE values. Towards ``tf`` the finite-horizon gains fade to ``Qf`` (zero by default); the
    networks were fitted at the CARE gains and the adaptation then runs away (measured on the
    cart-pendulum: the gains leave 1e-3 at 20.99 s, the pole falls at 21.4 s)."""
    n_a = lqr.weights.n_a
    count = len(lqr.t)
    gains = np.hstack([lqr.K_d.reshape(count, -1), lqr.C_d.reshape(count, -1)])
    steady = np.concatenate([lqr.P_inf[n_a:, :n_a].ravel(), lqr.P_inf[n_a:, n_a:].ravel()])
    departure = np.linalg.norm(gains - steady, axis=1) / np.linalg.norm(steady)
    outside = np.nonzero(departure > STEADY_TOLERANCE)[0]
    if outside.size and outside[0] == 0:
        raise ValidationError("lqr.tf", f"{lqr.weights.tf:g} s: the gains K_d, C_d are never "
                              f"within {STEADY_TOLERANCE:g} of their steady state",
                              "a horizon long enough for the Riccati solution to settle (a "
                              "longer lqr.tf)")
    last = lqr.t[outside[0] - 1] if outside.size else lqr.t[-1]
    return float(max(lqr.t[0], np.floor(round(last * 10.0, 6)) / 10.0))


def _block(layout, name: str) -> Block:
    """The block ``name`` of a layout."""
    for blk in layout:
        if blk.name == name:
            return blk
    raise KeyError(f"no block {name!r} in the controller state; blocks: "
                   f"{[blk.name for blk in layout]}")
