"""Stage 2 — the manipulator dynamics from the Lagrangian (paper eqs. (4)–(5)).

``derive(robot)`` builds, in CasADi ``SX``, the kinetic energy ``T(q, q̇)`` from the link
velocities, the potential energy ``V(q)``, and

* ``M(q) = ∂²T/∂q̇²`` (the mass matrix),
* ``C(q, q̇)`` from the Christoffel symbols of the first kind,
  ``C_kj = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j - ∂M_ij/∂q_k) q̇_i = ½ (Ṁ + J - Jᵀ)_kj`` with
  ``J = ∂(M q̇)/∂q``; both ``Ṁ`` and ``J`` come from the one Jacobian ``∂ vec(M)/∂q``,
* ``g(q) = ∂V/∂q``,
* the noise-free forward dynamics ``q̈ = M⁻¹ (I0ᵀ τ_a - C q̇ - g)`` by an ``LDLᵀ`` solve
  (no explicit inverse; ``M`` is SPD).

``check_properties(dynamics)`` is the property check any user can run on any robot: ``M``
symmetric positive definite, ``Ṁ - 2C`` skew-symmetric, the forward dynamics solving (5), and
energy conserved by the unforced dynamics over an accurate integration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from .errors import ModelError, VerificationError
from .robot import Robot
from .sampling import sample_states


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (URDF convention) as a numpy 3×3 matrix."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def _constant(matrix: np.ndarray) -> ca.SX:
    """A numeric matrix as SX, with exact zeros and ones kept structural (cleaner expressions)."""
    matrix = np.where(np.abs(matrix) < 1e-15, 0.0, matrix)
    matrix = np.where(np.abs(matrix - 1.0) < 1e-15, 1.0, matrix)
    matrix = np.where(np.abs(matrix + 1.0) < 1e-15, -1.0, matrix)
    return ca.sparsify(ca.SX(ca.DM(matrix)))


def axis_angle_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues): ``cI + (1-c) a aᵀ + s [a]×``."""
    c, s = ca.cos(angle), ca.sin(angle)
    a = np.asarray(axis, dtype=float)
    outer = _constant(np.outer(a, a))
    cross = _constant(np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]))
    return c * _constant(np.eye(3) - np.outer(a, a)) + outer + s * cross


@dataclass(frozen=True, eq=False)
class Dynamics:
    """Symbolic dynamics ``M q̈ + C q̇ + g = I0ᵀ τ_a`` of a robot (noise-free part of (5)).

    Attributes
    ----------
    robot : Robot
    q, dq : SX (n×1)
        Joint coordinates and velocities, named ``q_<link>`` and ``dq_<link>``.
    tau_a : SX ((n-1)×1)
        Actuated joint torques/forces, named ``tau_<link>``.
    kinetic, potential : SX (scalar)
        ``T(q, q̇)`` (J) and ``V(q)`` (J).
    M, C, g : SX
        Mass matrix (n×n), Christoffel Coriolis matrix (n×n), gravity vector (n×1).
    ddq : SX (n×1)
        Noise-free forward dynamics.
    """

    robot: Robot
    q: ca.SX
    dq: ca.SX
    tau_a: ca.SX
    kinetic: ca.SX
    potential: ca.SX
    M: ca.SX
    C: ca.SX
    g: ca.SX
    ddq: ca.SX
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return self.robot.n

    def function(self, label: str) -> ca.Function:
        """A cached numeric CasADi Function: ``"M"``, ``"C"``, ``"g"``, ``"ddq"``, ``"energy"``
        or ``"Mdot"`` (``Ṁ = Σ_i ∂M/∂q_i q̇_i`` by forward-mode AD, independent of ``C``)."""
        if label not in self._cache:
            q, dq, tau = self.q, self.dq, self.tau_a
            if label == "Mdot":
                mdot = ca.reshape(ca.jtimes(ca.vec(self.M), q, dq), self.n, self.n)
                fn = ca.Function("Mdot", [q, dq], [mdot], ["q", "dq"], ["Mdot"])
            else:
                table = {
                    "M": ([q], [self.M], ["q"], ["M"]),
                    "C": ([q, dq], [self.C], ["q", "dq"], ["C"]),
                    "g": ([q], [self.g], ["q"], ["g"]),
                    "ddq": ([q, dq, tau], [self.ddq], ["q", "dq", "tau_a"], ["ddq"]),
                    "energy": ([q, dq], [self.kinetic, self.potential], ["q", "dq"], ["T", "V"]),
                }
                if label not in table:
                    raise KeyError(f"unknown dynamics function {label!r}; known: "
                                   f"{sorted(table) + ['Mdot']}")
                inputs, outputs, names_in, names_out = table[label]
                fn = ca.Function(label, inputs, outputs, names_in, names_out)
            self._cache[label] = fn
        return self._cache[label]


_LINK_STEPS: dict[str, ca.Function] = {}


def _link_step(joint: str) -> ca.Function:
    """One link of the energy recursion of :func:`_kinematics` as an SX Function whose link
    constants are inputs; built once per joint type and called with each link's numbers (the
    call substitutes them and CasADi's SX drops the products with structural zeros and ones,
    so the expressions are those of writing every link out, at a fraction of the Python work).
    """
    if joint in _LINK_STEPS:
        return _LINK_STEPS[joint]
    sym = ca.SX.sym
    omega, velocity, speed2 = sym("omega", 3), sym("v", 3), sym("speed2")
    # gravity in the parent frame, and g·p of the parent frame's origin (p in the world)
    gravity, height = sym("g", 3), sym("h")
    q, dq = sym("q"), sym("dq")
    constants = sym("constants", 28)  # one input: converting one vector per link is the cheap part
    xyz, axis, com = constants[0:3], constants[12:15], constants[15:18]
    placement = ca.reshape(constants[3:12], 3, 3)
    inertia, mass = ca.reshape(constants[18:27], 3, 3), constants[27]
    # velocity of the joint origin, in the parent frame, and its squared norm
    lever = ca.cross(omega, xyz)
    speed2_j = speed2 + 2.0 * ca.dot(velocity, lever) + ca.dot(lever, lever)
    velocity_j = placement.T @ (velocity + lever)
    omega_j = placement.T @ omega
    height_j = height + ca.dot(gravity, xyz)
    gravity_j = placement.T @ gravity
    if joint == "revolute":
        c, s = ca.cos(q), ca.sin(q)
        skew = ca.vertcat(ca.horzcat(0, -axis[2], axis[1]), ca.horzcat(axis[2], 0, -axis[0]),
                          ca.horzcat(-axis[1], axis[0], 0))
        turn = c * (ca.SX.eye(3) - axis @ axis.T) + axis @ axis.T + s * skew  # Rodrigues
        velocity_l = turn.T @ velocity_j
        omega_l = turn.T @ omega_j + axis * dq
        gravity_l, height_l, speed2_l = turn.T @ gravity_j, height_j, speed2_j
    else:
        slide = ca.cross(omega_j, axis * q)
        speed2_l = speed2_j + 2.0 * ca.dot(velocity_j, slide) + ca.dot(slide, slide)
        velocity_l = velocity_j + slide
        speed2_l = speed2_l + 2.0 * dq * ca.dot(velocity_l, axis) + dq ** 2
        velocity_l = velocity_l + axis * dq
        omega_l, gravity_l = omega_j, gravity_j
        height_l = height_j + ca.dot(gravity_j, axis) * q
    lever = ca.cross(omega_l, com)
    com_speed2 = speed2_l + 2.0 * ca.dot(velocity_l, lever) + ca.dot(lever, lever)
    kinetic = 0.5 * mass * com_speed2 + 0.5 * ca.dot(omega_l, inertia @ omega_l)
    potential = -mass * (height_l + ca.dot(gravity_l, com))  # -m g·(p + R c)
    step = ca.Function(f"link_step_{joint}",
                       [omega, velocity, speed2, gravity, height, q, dq, constants],
                       [omega_l, velocity_l, speed2_l, gravity_l, height_l, kinetic, potential])
    _LINK_STEPS[joint] = step
    return step


def _clean(matrix) -> np.ndarray:
    """Exact zeros and ones kept exact (cleaner expressions, see :func:`_constant`)."""
    matrix = np.array(matrix, dtype=float)
    matrix = np.where(np.abs(matrix) < 1e-15, 0.0, matrix)
    matrix = np.where(np.abs(matrix - 1.0) < 1e-15, 1.0, matrix)
    return np.where(np.abs(matrix + 1.0) < 1e-15, -1.0, matrix)


def _kinematics(robot: Robot, q: ca.SX, dq: ca.SX, parameters: ca.SX | None = None
                ) -> tuple[ca.SX, ca.SX]:
    """Kinetic and potential energy of the chain.

    Velocities are propagated in body frames (``ω_i``, ``v_i`` of each frame origin) together
    with ``|v_i|²`` computed rotation-invariantly (``|Rᵀu|² = |u|²``), so that the kinetic energy
    has no ``sin² + cos²`` left for CasADi, which does not simplify trigonometry, to carry. The
    potential energy ``-m g·(p + R c)`` carries gravity in the body frames (``Rᵀ g``) and the
    scalar ``g·p`` instead of the world poses. One call of :func:`_link_step` per link.

    With ``parameters`` (the SX vector of :func:`parameter_names`), each link's mass, centre of
    mass, inertia and joint origin are those symbols instead of the robot's numbers.
    """
    omega, velocity, speed2 = ca.SX.zeros(3, 1), ca.SX.zeros(3, 1), ca.SX(0)  # base: at rest
    gravity, height = ca.SX(_clean(robot.gravity)), ca.SX(0)  # g in the base frame, g·p = 0
    kinetic, potential = ca.SX(0), ca.SX(0)
    for i, link in enumerate(robot.links):
        constants = _clean(np.concatenate([
            link.origin_xyz, rpy_matrix(link.origin_rpy).ravel(order="F"), link.axis, link.com,
            np.array(link.inertia).ravel(order="F"), [link.mass]]))
        if parameters is not None:
            mass, com, inertia, origin = _link_parameters(parameters, i)
            constants = ca.vertcat(origin, ca.DM(constants[3:15]), com, ca.vec(inertia), mass)
        omega, velocity, speed2, gravity, height, k_i, v_i = _link_step(link.joint)(
            omega, velocity, speed2, gravity, height, q[i], dq[i], constants)
        kinetic = kinetic + k_i
        potential = potential + v_i
    return kinetic, potential


# the physical parameters of one link in the parameter vector of :func:`parametric_dynamics`
LINK_PARAMETERS = ("mass", "com[0]", "com[1]", "com[2]", "inertia[xx]", "inertia[yy]",
                   "inertia[zz]", "inertia[xy]", "inertia[xz]", "inertia[yz]",
                   "origin_xyz[0]", "origin_xyz[1]", "origin_xyz[2]")
PARAMETER_UNITS = ("kg",) + ("m",) * 3 + ("kg m^2",) * 6 + ("m",) * 3


def parameter_names(robot: Robot) -> tuple[str, ...]:
    """Names of the plant parameter vector ``p``: per link (joint order) ``<link>.mass`` (kg),
    ``<link>.com[0..2]`` (m, link frame), ``<link>.inertia[xx, yy, zz, xy, xz, yz]`` (kg·m², about
    the centre of mass) and ``<link>.origin_xyz[0..2]`` (m, the joint's origin in the parent)."""
    return tuple(f"{name}.{key}" for name in robot.joint_names for key in LINK_PARAMETERS)


def plant_parameters(robot: Robot) -> np.ndarray:
    """The parameter vector ``p`` of :func:`parameter_names` for ``robot`` (its numbers)."""
    rows = []
    for link in robot.links:
        inertia = np.array(link.inertia)
        rows += [link.mass, *link.com, inertia[0, 0], inertia[1, 1], inertia[2, 2],
                 inertia[0, 1], inertia[0, 2], inertia[1, 2], *link.origin_xyz]
    return np.array(rows, dtype=float)


def _link_parameters(parameters: ca.SX, i: int) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Mass, centre of mass, inertia (3×3, symmetric) and origin of link ``i`` in ``p``."""
    p = parameters[len(LINK_PARAMETERS) * i:len(LINK_PARAMETERS) * (i + 1)]
    xx, yy, zz, xy, xz, yz = (p[k] for k in range(4, 10))
    inertia = ca.vertcat(ca.horzcat(xx, xy, xz), ca.horzcat(xy, yy, yz), ca.horzcat(xz, yz, zz))
    return p[0], p[1:4], inertia, p[10:13]


@dataclass(frozen=True, eq=False)
class ParametricDynamics:
    """``M(q, p)``, ``C(q, q̇, p)``, ``g(q, p)`` of a robot's structure (joint types, axes and
    orientations fixed) with its physical parameters ``p`` (:func:`parameter_names`) symbolic."""

    robot: Robot
    q: ca.SX
    dq: ca.SX
    p: ca.SX
    M: ca.SX
    C: ca.SX
    g: ca.SX

    @property
    def n(self) -> int:
        return self.robot.n


def parametric_dynamics(robot: Robot) -> ParametricDynamics:
    """The Lagrangian dynamics (4)–(5) of ``robot`` with its mass, centre-of-mass, inertia and
    joint-origin numbers replaced by the symbols ``p`` (:func:`parameter_names`); at
    ``p = plant_parameters(r)`` they are those of :func:`derive` for any robot ``r`` of the same
    structure (a mis-modelled plant is a point ``p``, no new derivation)."""
    q = ca.SX.sym("q", robot.n)
    dq = ca.SX.sym("dq", robot.n)
    p = ca.SX.sym("p", len(LINK_PARAMETERS) * robot.n)
    kinetic, potential = _kinematics(robot, q, dq, p)
    M = ca.hessian(kinetic, dq)[0]  # (4)-(5): M = ∂²T/∂q̇²
    return ParametricDynamics(robot, q, dq, p, M, christoffel(M, q, dq), ca.gradient(potential, q))


def christoffel(M: ca.SX, q: ca.SX, dq: ca.SX) -> ca.SX:
    """Coriolis matrix from the Christoffel symbols, with one Jacobian of ``vec(M)``.

    With ``D = ∂ vec(M)/∂q`` (n²×n), ``Ṁ = reshape(D q̇)`` and
    ``J = [reshape(D[:, j]) q̇]_j = ∂(M q̇)/∂q``; then ``C = ½ (Ṁ + J - Jᵀ)``, so that
    ``Ṁ - 2C = Jᵀ - J`` is skew-symmetric by construction.
    """
    n = q.numel()
    dvec = ca.jacobian(ca.vec(M), q)
    mdot = ca.reshape(dvec @ dq, n, n)
    # J[i, j] = Σ_k ∂M[i, k]/∂q_j q̇_k: one product with the block diagonal kron(I, q̇)
    jac = ca.reshape(dvec, n, n * n) @ ca.kron(ca.SX.eye(n), dq)
    return 0.5 * (mdot + jac - jac.T)


def spd_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """Solve ``A x = b`` for a symbolic SPD ``A`` by ``LDLᵀ`` (no explicit inverse)."""
    if A.shape == (1, 1):
        return b / A
    D, LT, p = ca.ldl(A)
    return ca.ldl_solve(b, D, LT, p)


def derive(robot: Robot, samples: int = 64, seed: int = 0) -> Dynamics:
    """Derive the symbolic dynamics of ``robot`` from its Lagrangian ``L = T - V``.

    Raises
    ------
    ModelError
        If ``M`` is singular (a joint that moves no mass or inertia) at a sampled state.
    """
    names = robot.joint_names
    q = ca.vertcat(*[ca.SX.sym(f"q_{name}") for name in names])
    dq = ca.vertcat(*[ca.SX.sym(f"dq_{name}") for name in names])
    tau_a = ca.vertcat(*[ca.SX.sym(f"tau_{name}") for name in names[:-1]])
    kinetic, potential = _kinematics(robot, q, dq)
    M = ca.hessian(kinetic, dq)[0]  # (4)-(5): M = ∂²T/∂q̇²
    C = christoffel(M, q, dq)
    g = ca.gradient(potential, q)
    rhs = ca.vertcat(tau_a, ca.SX(0)) - C @ dq - g  # I0ᵀ τ_a - C q̇ - g
    ddq = spd_solve(M, rhs)
    dynamics = Dynamics(robot, q, dq, tau_a, kinetic, potential, M, C, g, ddq)
    _require_nonsingular(dynamics, samples, seed)
    return dynamics


def _require_nonsingular(dynamics: Dynamics, samples: int, seed: int) -> None:
    robot = dynamics.robot
    n = robot.n
    qs, _ = sample_states(robot, samples, seed)
    # every sample in one call (map) and one batched eigendecomposition
    stacked = np.array(dynamics.function("M").map(len(qs))(qs.T)).reshape(n, len(qs), n)
    matrices = np.transpose(stacked, (1, 0, 2))
    matrices = 0.5 * (matrices + np.transpose(matrices, (0, 2, 1)))
    spectra = np.linalg.eigvalsh(matrices)
    for qk, eigenvalues, matrix in zip(qs, spectra, matrices):
        if eigenvalues[0] <= 1e-12 * max(eigenvalues[-1], 1e-300):
            eigenvalues, vectors = np.linalg.eigh(matrix)
            joint = robot.joint_names[int(np.argmax(np.abs(vectors[:, 0])))]
            raise ModelError(
                f"robot {robot.name!r}: the mass matrix is singular at q = {np.round(qk, 4)} "
                f"(eigenvalues {np.array2string(eigenvalues, precision=3)}); joint {joint!r} "
                "moves no mass or inertia there. Give its link a mass off the joint axis "
                "(revolute) or make sure no two joints produce the same motion.")


@dataclass(frozen=True)
class PropertyReport:
    """Outcome of :func:`check_properties`: worst relative residual of each property.

    Attributes
    ----------
    samples : int
        Number of sampled states.
    symmetry : float
        ``max ‖M - Mᵀ‖ / ‖M‖``.
    definiteness : float
        ``min λ_min(M) / λ_max(M)`` (must be > 0).
    skew : float
        ``max ‖N + Nᵀ‖ / (‖Ṁ‖ + 2‖C‖)`` with ``N = Ṁ - 2C`` and ``Ṁ`` by forward-mode AD.
    forward_dynamics : float
        ``max ‖M q̈ + C q̇ + g - I0ᵀ τ_a‖ / (‖M q̈‖ + ‖C q̇‖ + ‖g‖ + ‖τ_a‖)`` for the derived ``q̈``.
    energy_drift : float
        ``max |E(t) - E(0)| / max T`` along unforced trajectories integrated with DOP853.
    tolerances : dict
        The bound each figure is held to.
    """

    samples: int
    symmetry: float
    definiteness: float
    skew: float
    forward_dynamics: float
    energy_drift: float
    tolerances: dict

    def failures(self) -> list[str]:
        """Human-readable list of the properties that do not hold."""
        out = []
        t = self.tolerances
        if not self.symmetry <= t["symmetry"]:
            out.append(f"M is not symmetric (relative asymmetry {self.symmetry:.3g})")
        if not self.definiteness > 0.0:
            out.append(f"M is not positive definite (min λ_min/λ_max {self.definiteness:.3g})")
        if not self.skew <= t["skew"]:
            out.append(f"Ṁ - 2C is not skew-symmetric (relative residual {self.skew:.3g})")
        if not self.forward_dynamics <= t["forward_dynamics"]:
            out.append(f"forward dynamics do not solve (5) (residual {self.forward_dynamics:.3g})")
        if not self.energy_drift <= t["energy_drift"]:
            out.append(f"energy is not conserved unforced (relative drift "
                       f"{self.energy_drift:.3g})")
        return out

    @property
    def passed(self) -> bool:
        return not self.failures()


DEFAULT_TOLERANCES = {"symmetry": 1e-13, "skew": 1e-12, "forward_dynamics": 1e-11,
                      "energy_drift": 1e-7}


def check_properties(dynamics: Dynamics, samples: int = 32, seed: int = 1,
                     trajectories: int = 3, horizon_s: float = 1.0) -> PropertyReport:
    """Check the physical properties of derived dynamics at seeded random states.

    The energy check integrates ``M q̈ = -C q̇ - g`` (solved numerically here, independently of
    the derived forward dynamics) with scipy's DOP853 at ``rtol = 1e-11`` and measures the drift
    of ``E = T + V``. A deliberately broken ``C`` or ``g`` fails it.
    """
    robot = dynamics.robot
    n = robot.n
    fM, fC, fg = dynamics.function("M"), dynamics.function("C"), dynamics.function("g")
    fddq, fMdot, fE = dynamics.function("ddq"), dynamics.function("Mdot"), dynamics.function("energy")
    rng = np.random.default_rng(seed)
    qs, dqs = sample_states(robot, samples, seed)
    symmetry = skew = residual = 0.0
    definiteness = np.inf
    for qk, dqk in zip(qs, dqs):
        M = np.array(fM(qk))
        C = np.array(fC(qk, dqk))
        g = np.array(fg(qk)).ravel()
        Mdot = np.array(fMdot(qk, dqk))
        symmetry = max(symmetry, np.linalg.norm(M - M.T) / np.linalg.norm(M))
        eigenvalues = np.linalg.eigvalsh(0.5 * (M + M.T))
        definiteness = min(definiteness, eigenvalues[0] / eigenvalues[-1])
        N = Mdot - 2.0 * C
        skew = max(skew, np.linalg.norm(N + N.T)
                   / max(np.linalg.norm(Mdot) + 2.0 * np.linalg.norm(C), 1e-300))
        tau = rng.normal(0.0, 5.0, n - 1)
        ddq = np.array(fddq(qk, dqk, tau)).ravel()
        forcing = np.concatenate([tau, [0.0]])
        lhs = M @ ddq + C @ dqk + g - forcing
        scale = (np.linalg.norm(M @ ddq) + np.linalg.norm(C @ dqk) + np.linalg.norm(g)
                 + np.linalg.norm(tau))
        residual = max(residual, np.linalg.norm(lhs) / max(scale, 1e-300))

    def unforced(_t: float, x: np.ndarray) -> np.ndarray:
        qk, dqk = x[:n], x[n:]
        M = np.array(fM(qk))
        rhs = -np.array(fC(qk, dqk)) @ dqk - np.array(fg(qk)).ravel()
        return np.concatenate([dqk, np.linalg.solve(M, rhs)])

    drift = 0.0
    for qk, dqk in zip(qs[:trajectories], dqs[:trajectories]):
        solution = solve_ivp(unforced, (0.0, horizon_s), np.concatenate([qk, dqk]),
                             method="DOP853", rtol=1e-11, atol=1e-12, dense_output=False,
                             t_eval=np.linspace(0.0, horizon_s, 51))
        energies = np.array([[float(v) for v in fE(x[:n], x[n:])] for x in solution.y.T])
        total = energies.sum(axis=1)
        scale = max(float(np.max(np.abs(energies[:, 0]))), 1e-300)
        drift = max(drift, float(np.max(np.abs(total - total[0]))) / scale)

    return PropertyReport(samples, float(symmetry), float(definiteness), float(skew),
                          float(residual), drift, dict(DEFAULT_TOLERANCES))


def require_properties(report: PropertyReport, name: str) -> None:
    """Raise :class:`VerificationError` if any property of ``report`` fails."""
    if not report.passed:
        raise VerificationError(f"robot {name!r}: the derived dynamics fail their property "
                                "check: " + "; ".join(report.failures()))


__all__ = ["Dynamics", "derive", "christoffel", "spd_solve", "check_properties",
           "require_properties", "PropertyReport", "ModelError"]
