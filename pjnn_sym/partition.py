"""Stage 3 — the actuated/passive partition (paper eqs. (6)–(12), corrected: docs/method.md).

With ``q = [q_a; q_b]`` (passive joint last), ``M``, ``C`` and ``g`` split into blocks (4)
and the actuated subsystem (9) is

    𝓜 q̈_a + 𝓒_a q̇_a + 𝓒_b q̇_b = τ_a - 𝓖 - 𝓢 ẇ,

with ``𝓜 = S_b = M_a - M_ab M_b⁻¹ M_ba`` and ``𝓢 = S_b I0 M⁻¹``. From the block inverse (6)
(whose lower-left block carries a minus sign, correction (6) in docs/method.md) the first block row of ``M⁻¹`` is
``S_b⁻¹ [I, -M_ab M_b⁻¹]``, so ``𝓢 = [I, -M_ab M_b⁻¹]`` and ``𝓒 = 𝓢 C``, ``𝓖 = 𝓢 g`` need only
the scalar ``M_b``, never ``M⁻¹``. The passive row (10) is
``M_b q̈_b + C_b q̇_b + g_b + M_ba q̈_a + C_ba q̇_a = 0`` (noise-free part).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .dynamics import Dynamics, spd_solve
from .errors import ModelError
from .sampling import sample_states

COUPLING_RTOL = 1e-9

BLOCK_NAMES = ("M_a", "M_ab", "M_ba", "M_b", "C_a", "C_ab", "C_ba", "C_b", "g_a", "g_b",
               "S_a", "S_b", "calM", "calS", "calC_a", "calC_b", "calG", "A_a", "A_b", "B")


@dataclass(frozen=True, eq=False)
class Partition:
    """The ``q_a``/``q_b`` subsystems of a robot, symbolic in ``(q, q̇)``.

    Attributes follow the paper: blocks ``M_a, M_ab, M_ba, M_b``, ``C_a, C_ab, C_ba, C_b``,
    ``g_a, g_b`` of (4); Schur complements ``S_a`` (scalar) and ``S_b`` of (6); ``calM`` = 𝓜,
    ``calS`` = 𝓢, ``calC_a``, ``calC_b`` = 𝓒_a, 𝓒_b and ``calG`` = 𝓖 of (8)–(9); ``A_a``,
    ``A_b``, ``B`` of (12). ``qbar_a = [q_a; q̇_a]`` and ``qbar_b = [q_b; q̇_b]``.
    """

    dynamics: Dynamics
    M_a: ca.SX
    M_ab: ca.SX
    M_ba: ca.SX
    M_b: ca.SX
    C_a: ca.SX
    C_ab: ca.SX
    C_ba: ca.SX
    C_b: ca.SX
    g_a: ca.SX
    g_b: ca.SX
    S_a: ca.SX
    S_b: ca.SX
    calM: ca.SX
    calS: ca.SX
    calC_a: ca.SX
    calC_b: ca.SX
    calG: ca.SX
    A_a: ca.SX
    A_b: ca.SX
    B: ca.SX
    qbar_a: ca.SX
    qbar_b: ca.SX
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def n_a(self) -> int:
        """Number of actuated joints ``n - 1``."""
        return self.dynamics.n - 1

    def blocks(self) -> ca.Function:
        """Numeric Function ``(q, dq) -> every matrix of BLOCK_NAMES``."""
        if "blocks" not in self._cache:
            d = self.dynamics
            self._cache["blocks"] = ca.Function(
                "partition_blocks", [d.q, d.dq], [getattr(self, k) for k in BLOCK_NAMES],
                ["q", "dq"], list(BLOCK_NAMES))
        return self._cache["blocks"]

    def evaluate(self, q: np.ndarray, dq: np.ndarray) -> dict[str, np.ndarray]:
        """Every matrix of the partition at a state, as numpy arrays."""
        values = self.blocks()(q=q, dq=dq)
        return {k: np.array(values[k]) for k in BLOCK_NAMES}


def partition(dynamics: Dynamics, samples: int = 64, seed: int = 2) -> Partition:
    """Split ``dynamics`` into the actuated subsystem (9)/(11) and the passive row (10).

    Raises
    ------
    ModelError
        If the passive joint has no inertial coupling to the actuated ones (``M_ba ≡ 0``): the
        actuated joints then cannot move it, and the method does not apply.
    """
    d = dynamics
    n = d.n
    a = slice(0, n - 1)
    M, C, g = d.M, d.C, d.g
    M_a, M_ab, M_ba, M_b = M[a, a], M[a, n - 1], M[n - 1, a], M[n - 1, n - 1]
    C_a, C_ab, C_ba, C_b = C[a, a], C[a, n - 1], C[n - 1, a], C[n - 1, n - 1]
    g_a, g_b = g[a], g[n - 1]
    _require_coupling(d, M_ba, M_b, samples, seed)
    S_b = M_a - M_ab @ M_ba / M_b  # (6): Schur complement of M_b
    S_a = M_b - M_ba @ spd_solve(M_a, M_ab)  # (6): Schur complement of M_a
    calM = S_b  # (8)
    calS = ca.horzcat(ca.SX.eye(n - 1), -M_ab / M_b)  # 𝓢 = S_b I0 M⁻¹ = [I, -M_ab M_b⁻¹] (docs/method.md)
    calC = calS @ C  # (8)
    calC_a, calC_b = calC[:, a], calC[:, n - 1]
    calG = calS @ g  # (8)
    zero_a, eye_a = ca.SX.zeros(n - 1, n - 1), ca.SX.eye(n - 1)
    solved = spd_solve(calM, ca.horzcat(calC_a, calC_b))  # 𝓜⁻¹ [𝓒_a, 𝓒_b], one factorisation
    A_a = ca.vertcat(ca.horzcat(zero_a, eye_a), ca.horzcat(zero_a, -solved[:, :n - 1]))  # (12)
    A_b = ca.vertcat(ca.SX.zeros(n - 1, 2),
                     ca.horzcat(ca.SX.zeros(n - 1, 1), -solved[:, n - 1]))  # (12)
    B = ca.vertcat(zero_a, eye_a)  # (12)
    qbar_a = ca.vertcat(d.q[a], d.dq[a])
    qbar_b = ca.vertcat(d.q[n - 1], d.dq[n - 1])
    return Partition(d, M_a, M_ab, M_ba, M_b, C_a, C_ab, C_ba, C_b, g_a, g_b, S_a, S_b, calM,
                     calS, calC_a, calC_b, calG, A_a, A_b, B, qbar_a, qbar_b)


def _require_coupling(d: Dynamics, M_ba: ca.SX, M_b: ca.SX, samples: int, seed: int) -> None:
    robot = d.robot
    passive = robot.links[-1]
    where = f"robot.links[{robot.n - 1}] ({passive.name})"
    if M_ba.is_zero():
        raise ModelError(
            f"{where}: the passive joint has no inertial coupling to the actuated joints "
            "(M_ba is identically zero), so no actuated motion can drive it and the method "
            "cannot control it. Move its link's centre of mass off the joint axis, or tilt the "
            "axis so that the actuated motion accelerates the passive link.")
    qs, _ = sample_states(robot, samples, seed)
    # every sample in one call: max |M_ba| and max |M| per configuration
    size = ca.Function("coupling", [d.q], [ca.mmax(ca.fabs(M_ba)), ca.mmax(ca.fabs(d.M))])
    m_ba, full = (np.array(v).ravel() for v in size.map(len(qs))(qs.T))
    worst = float(np.max(m_ba / full))
    if worst <= COUPLING_RTOL:
        raise ModelError(
            f"{where}: the passive joint has no inertial coupling to the actuated joints "
            f"(max |M_ba| / max |M| = {worst:.2e} over {samples} sampled configurations), so no "
            "actuated motion can drive it and the method cannot control it. Move its link's "
            "centre of mass off the joint axis, or tilt the axis so that the actuated motion "
            "accelerates the passive link.")


def block_inverse(M_a: np.ndarray, M_ab: np.ndarray, M_ba: np.ndarray,
                  M_b: np.ndarray) -> np.ndarray:
    """``M⁻¹`` assembled from its blocks by (6), with the corrected lower-left sign.

    ``M⁻¹ = [[S_b⁻¹, -M_a⁻¹ M_ab S_a⁻¹], [-M_b⁻¹ M_ba S_b⁻¹, S_a⁻¹]]`` (correction (6): printed ``+``).
    """
    M_ab = M_ab.reshape(-1, 1)
    M_ba = M_ba.reshape(1, -1)
    M_b = float(np.asarray(M_b).reshape(()))
    S_b = M_a - M_ab @ M_ba / M_b
    S_a = M_b - (M_ba @ np.linalg.solve(M_a, M_ab)).item()
    S_b_inv = np.linalg.inv(S_b)
    upper = np.hstack([S_b_inv, -np.linalg.solve(M_a, M_ab) / S_a])
    lower = np.hstack([-(M_ba @ S_b_inv) / M_b, [[1.0 / S_a]]])  # (6) corrected: minus sign
    return np.vstack([upper, lower])


def subsystem_accelerations(values: dict[str, np.ndarray], dq: np.ndarray,
                            tau_a: np.ndarray) -> np.ndarray:
    """``q̈`` from the subsystems: (9) solved for ``q̈_a``, then (10) for ``q̈_b`` (noise-free)."""
    n_a = len(tau_a)
    dq_a, dq_b = dq[:n_a], dq[n_a]
    rhs = tau_a - values["calG"].ravel() - values["calC_a"] @ dq_a - values["calC_b"].ravel() * dq_b
    ddq_a = np.linalg.solve(values["calM"], rhs)  # (9)
    M_b = float(values["M_b"].reshape(()))
    ddq_b = -(float(values["C_b"].reshape(())) * dq_b + float(values["g_b"].reshape(()))
              + (values["M_ba"] @ ddq_a).item() + (values["C_ba"] @ dq_a).item()) / M_b  # (10)
    return np.concatenate([ddq_a, [ddq_b]])


@dataclass(frozen=True)
class PartitionReport:
    """Worst relative residuals of the partition identities at sampled states.

    Attributes
    ----------
    block_inverse : float
        ``‖(6) - inv(M)‖ / ‖inv(M)‖``.
    calS : float
        ``‖[I, -M_ab M_b⁻¹] - S_b I0 inv(M)‖``, and ``𝓒``, ``𝓖`` against the ``inv(M)`` formulas.
    subsystems : float
        ``q̈`` from (9)+(10) against the forward dynamics of (5).
    state_space : float
        ``A_a q̄_a + A_b q̄_b + B 𝓜⁻¹ (τ_a - 𝓖)`` of (11) against ``[q̇_a; q̈_a]`` from (5).
    """

    samples: int
    block_inverse: float
    calS: float
    subsystems: float
    state_space: float
    tolerance: float = 1e-9

    def failures(self) -> list[str]:
        return [f"{name} residual {value:.3g} > {self.tolerance:g}"
                for name, value in (("block inverse (6)", self.block_inverse),
                                    ("𝓢, 𝓒, 𝓖 (8)", self.calS),
                                    ("(9)+(10) against (5)", self.subsystems),
                                    ("state space (11)", self.state_space))
                if not value <= self.tolerance]

    @property
    def passed(self) -> bool:
        return not self.failures()


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def verify_partition(part: Partition, samples: int = 32, seed: int = 3) -> PartitionReport:
    """Check every partition identity at seeded random states (independent numpy formulas)."""
    d = part.dynamics
    n_a = d.n - 1
    fddq = d.function("ddq")
    rng = np.random.default_rng(seed)
    qs, dqs = sample_states(d.robot, samples, seed)
    worst = dict(block_inverse=0.0, calS=0.0, subsystems=0.0, state_space=0.0)
    I0 = np.hstack([np.eye(n_a), np.zeros((n_a, 1))])
    for qk, dqk in zip(qs, dqs):
        v = part.evaluate(qk, dqk)
        M = np.array(d.function("M")(qk))
        C = np.array(d.function("C")(qk, dqk))
        g = np.array(d.function("g")(qk)).ravel()
        M_inv = np.linalg.inv(M)
        inverse = block_inverse(v["M_a"], v["M_ab"], v["M_ba"], v["M_b"])
        worst["block_inverse"] = max(worst["block_inverse"], _relative(inverse, M_inv))
        S_dense = v["S_b"] @ I0 @ M_inv
        worst["calS"] = max(worst["calS"], _relative(v["calS"], S_dense),
                            _relative(np.hstack([v["calC_a"], v["calC_b"]]), S_dense @ C),
                            _relative(v["calG"].ravel(), S_dense @ g))
        tau = rng.normal(0.0, 5.0, n_a)
        ddq = np.array(fddq(qk, dqk, tau)).ravel()
        worst["subsystems"] = max(worst["subsystems"],
                                  _relative(subsystem_accelerations(v, dqk, tau), ddq))
        qbar_a = np.concatenate([qk[:n_a], dqk[:n_a]])
        qbar_b = np.array([qk[n_a], dqk[n_a]])
        rhs = v["A_a"] @ qbar_a + v["A_b"] @ qbar_b + v["B"] @ np.linalg.solve(
            v["calM"], tau - v["calG"].ravel())  # (11), noise-free
        worst["state_space"] = max(worst["state_space"],
                                   _relative(rhs, np.concatenate([dqk[:n_a], ddq[:n_a]])))
    return PartitionReport(samples, **worst)
