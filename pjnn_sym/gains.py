"""Stage 'gains' — the ideal model-matching gains of (23)–(27).

With the control law (23) ``τ_a = G + K q̄_a + L q̄_b + T r_m``, the actuated subsystem (11)
becomes the reference model (13) exactly when (25) holds, which gives (26)–(27):

    K = 𝓜 ([A_m1, A_m2] - [A_a1, A_a2]) = [-𝓜 M_d⁻¹ K_d,  𝓒_a - 𝓜 M_d⁻¹ C_d]
    L = -𝓜 [A_b1, A_b2] = [0, 𝓒_b]
    T = 𝓜 M_d⁻¹,   G = 𝓖

using ``A_a1 = 0``, ``A_a2 = -𝓜⁻¹ 𝓒_a``, ``A_b1 = 0``, ``A_b2 = -𝓜⁻¹ 𝓒_b`` (12) and
``A_m1 = -M_d⁻¹ K_d``, ``A_m2 = -M_d⁻¹ C_d`` (14). The general form with ``A_a``, ``A_b`` is
built (not the simplified one), so the identity check exercises (12) too.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .dynamics import spd_solve
from .partition import Partition
from .sampling import sample_states


@dataclass(frozen=True, eq=False)
class IdealGains:
    """``K, L, T, G`` of (26)–(27) as SX in ``(q, dq)`` and the symbolic ``M_d, K_d, C_d``."""

    partition: Partition
    M_d: ca.SX
    K_d: ca.SX
    C_d: ca.SX
    K: ca.SX
    L: ca.SX
    T: ca.SX
    G: ca.SX

    def function(self, name: str = "ideal_gains") -> ca.Function:
        """``(q, dq, Md, Kd, Cd) -> (K, L, T, G)`` with dense outputs."""
        d = self.partition.dynamics
        return ca.Function(name, [d.q, d.dq, self.M_d, self.K_d, self.C_d],
                           [ca.densify(x) for x in (self.K, self.L, self.T, self.G)],
                           ["q", "dq", "Md", "Kd", "Cd"], ["K", "L", "T", "G"])


def ideal_gains(part: Partition) -> IdealGains:
    """Build (26)–(27) from the partition; ``M_d``, ``K_d``, ``C_d`` stay symbolic inputs."""
    n_a = part.n_a
    M_d = ca.SX.sym("Md", n_a, n_a)
    K_d = ca.SX.sym("Kd", n_a, n_a)
    C_d = ca.SX.sym("Cd", n_a, n_a)
    A_m_lower = -spd_solve(M_d, ca.horzcat(K_d, C_d))  # [A_m1, A_m2] of (14)
    A_a_lower = part.A_a[n_a:, :]  # [A_a1, A_a2] of (12)
    A_b_lower = part.A_b[n_a:, :]  # [A_b1, A_b2] of (12)
    K = part.calM @ (A_m_lower - A_a_lower)  # (26)
    L = -part.calM @ A_b_lower  # (27)
    T = spd_solve(M_d, part.calM).T  # (27): T = 𝓜 M_d⁻¹ (both symmetric)
    G = part.calG  # (26)
    return IdealGains(part, M_d, K_d, C_d, K, L, T, G)


def matching_residual(gains: IdealGains, samples: int = 32, seed: int = 4) -> float:
    """Worst relative mismatch between the closed loop (23)+(5) and the reference model (13).

    At seeded states and random SPD ``M_d``, random ``K_d, C_d, r_m``: ``τ_a`` from (23) with the
    ideal gains, ``q̈_a`` from the full forward dynamics (5), compared with
    ``q̈_m = -M_d⁻¹ (K_d q_a + C_d q̇_a) + M_d⁻¹ r_m`` of (13).
    """
    part = gains.partition
    d = part.dynamics
    n_a = part.n_a
    fgains = gains.function()
    fddq = d.function("ddq")
    rng = np.random.default_rng(seed)
    qs, dqs = sample_states(d.robot, samples, seed)
    worst = 0.0
    for q, dq in zip(qs, dqs):
        A = rng.normal(size=(n_a, n_a))
        Md = A @ A.T + 0.5 * np.eye(n_a)
        Kd, Cd = rng.normal(0, 10, (n_a, n_a)), rng.normal(0, 5, (n_a, n_a))
        r_m = rng.normal(0, 5, n_a)
        K, L, T, G = (np.array(v) for v in fgains(q, dq, Md, Kd, Cd))
        qbar_a = np.concatenate([q[:n_a], dq[:n_a]])
        qbar_b = np.array([q[n_a], dq[n_a]])
        tau = G.ravel() + K @ qbar_a + L @ qbar_b + T @ r_m  # (23)
        ddq_a = np.array(fddq(q, dq, tau)).ravel()[:n_a]
        ddq_m = np.linalg.solve(Md, -Kd @ q[:n_a] - Cd @ dq[:n_a] + r_m)  # (13)
        worst = max(worst, float(np.max(np.abs(ddq_a - ddq_m))
                                 / max(np.max(np.abs(ddq_m)), 1e-300)))
    return worst


def gains_from_parts(n_a: int) -> ca.Function:
    """``(M, C, g, Md, Kd, Cd) -> (K, L, T, G)`` by the closed forms of (26)–(27) (module
    docstring), for numeric or symbolic ``M``, ``C``, ``g`` of ``n = n_a + 1`` joints.

    One ``LDLᵀ`` solve by ``M_d`` gives ``T = 𝓜 M_d⁻¹`` (both symmetric, so ``T = (M_d⁻¹ 𝓜)ᵀ``),
    and ``K`` reuses it: ``𝓜 M_d⁻¹ K_d = T K_d``. The generated ``ideal_gains`` calls this after
    the generated ``mass_matrix``, ``coriolis`` and ``gravity``, so the C shares their code
    instead of repeating the whole model (for a planar 8-link chain 193 KiB of C less); the
    tests check it against :func:`ideal_gains`, the general form.
    """
    n = n_a + 1
    # MX: the products and the LDLᵀ solve by M_d are generated as loops, not unrolled
    M, C = ca.MX.sym("M", n, n), ca.MX.sym("C", n, n)
    g = ca.MX.sym("g", n)
    M_d, K_d, C_d = (ca.MX.sym(label, n_a, n_a) for label in ("Md", "Kd", "Cd"))
    s = -M[:n_a, n_a] / M[n_a, n_a]  # (8), docs/method.md: 𝓢 = [I, s] with s = -M_ab/M_b
    calM = M[:n_a, :n_a] + s @ M[n_a, :n_a]  # (6), (8): 𝓜 = S_b = M_a - M_ab M_ba / M_b
    calC = C[:n_a, :] + s @ C[n_a, :]  # (8): 𝓒 = 𝓢 C
    T = ca.solve(M_d, calM, "ldl").T  # (27): T = 𝓜 M_d⁻¹
    TK = T @ ca.horzcat(K_d, C_d)  # 𝓜 M_d⁻¹ [K_d, C_d] = -𝓜 [A_m1, A_m2] of (14)
    K = ca.horzcat(-TK[:, :n_a], calC[:, :n_a] - TK[:, n_a:])  # (26)
    L = ca.horzcat(ca.MX.zeros(n_a, 1), calC[:, n_a])  # (27)
    G = g[:n_a] + s * g[n_a]  # (26): 𝓖 = 𝓢 g
    return ca.Function("ideal_gains_from_parts", [M, C, g, M_d, K_d, C_d],
                       [ca.densify(x) for x in (K, L, T, G)],
                       ["M", "C", "g", "Md", "Kd", "Cd"], ["K", "L", "T", "G"])
