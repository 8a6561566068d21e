"""Stage 2: the Lagrangian dynamics against closed forms, and the property check."""

from __future__ import annotations

import dataclasses
import importlib.util

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS, design_path, relative_error
from pjnn_sym import Link, ModelError, Robot, VerificationError
from pjnn_sym.dynamics import check_properties, derive, require_properties
from pjnn_sym.sampling import sample_states

TOL = 1e-12


def _module(name):
    spec = importlib.util.spec_from_file_location(f"design_{name}", design_path(name))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _evaluate(dyn, q, dq, tau=None):
    M = np.array(dyn.function("M")(q))
    C = np.array(dyn.function("C")(q, dq))
    g = np.array(dyn.function("g")(q)).ravel()
    ddq = None if tau is None else np.array(dyn.function("ddq")(q, dq, tau)).ravel()
    return M, C, g, ddq


# ---- cart-pendulum: closed forms (53) and the corrected passive row (correction (53), (54)) ----

def _cart_pendulum_constants():
    cp = _module("cart_pendulum")
    return cp.CART_MASS_KG, cp.POLE_MASS_KG, cp.POLE_HALF_LENGTH_M, cp.GRAVITY_M_PER_S2


def test_cart_pendulum_matches_closed_form_53_and_passive_row(builds):
    dyn = builds["cart_pendulum"].dynamics
    Mc, m, l, grav = _cart_pendulum_constants()
    rng = np.random.default_rng(53)
    for _ in range(200):
        x, th = rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi)
        dx, dth = rng.uniform(-3, 3, 2)
        F = rng.normal(0, 20)
        M, C, g, ddq = _evaluate(dyn, [x, th], [dx, dth], [F])
        s, c = np.sin(th), np.cos(th)
        den = 4 * (Mc + m) - 3 * m * c ** 2
        ddx = (4 * m * l * dth ** 2 * s - 3 * m * grav * s * c + 4 * F) / den  # (53), q̈1
        ddth = 3 * ((Mc + m) * grav * s - F * c - m * l * dth ** 2 * s * c) / (l * den)  # correction (54)
        assert relative_error(ddq, [ddx, ddth]) < TOL
        assert abs(ddq[1] - 0.75 / l * (grav * s - ddq[0] * c)) < TOL * (1 + abs(ddq[1]))
        assert relative_error(M, [[Mc + m, m * l * c], [m * l * c, 4 * m * l ** 2 / 3]]) < TOL
        assert relative_error(C, [[0, -m * l * s * dth], [0, 0]]) < TOL
        assert relative_error(g, [0, -m * grav * l * s]) < TOL


def test_printed_54_is_not_the_passive_row(builds):
    """correction (54): the printed mixed expression disagrees with the Lagrangian derivation."""
    dyn = builds["cart_pendulum"].dynamics
    Mc, m, l, grav = _cart_pendulum_constants()
    worst = 0.0
    rng = np.random.default_rng(54)
    for _ in range(50):
        th, dth, F = rng.uniform(-1, 1), rng.uniform(-3, 3), rng.normal(0, 20)
        _, _, _, ddq = _evaluate(dyn, [0.0, th], [0.0, dth], [F])
        s, c = np.sin(th), np.cos(th)
        den = 4 * (Mc + m) - 3 * m * c ** 2
        printed = (3 * (Mc + m) * grav * s - 3 * m * dth ** 2 * s * c) / (l * den) \
            + 3 * m * grav * s * c / den - 0.75 * c * ddq[0]
        worst = max(worst, abs(printed - ddq[1]) / (1 + abs(ddq[1])))
    assert worst > 1e-2


# ---- Pendubot: the lumped θ1..θ5 closed form ----

def test_pendubot_matches_lumped_closed_form(builds):
    dyn = builds["pendubot"].dynamics
    module = _module("pendubot")
    t1, t2, t3, t4, t5 = module.THETA
    grav = module.GRAVITY_M_PER_S2
    qs, dqs = sample_states(dyn.robot, 200, seed=7)
    for q, dq in zip(qs, dqs):
        M, C, g, _ = _evaluate(dyn, q, dq)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        M_ref = [[t1 + t2 + 2 * t3 * c2, t2 + t3 * c2], [t2 + t3 * c2, t2]]
        C_ref = t3 * s2 * np.array([[-dq[1], -dq[0] - dq[1]], [dq[0], 0.0]])
        g_ref = [t4 * grav * np.cos(q[0]) + t5 * grav * np.cos(q[0] + q[1]),
                 t5 * grav * np.cos(q[0] + q[1])]
        assert relative_error(M, M_ref) < TOL
        assert relative_error(C, C_ref) < TOL
        assert relative_error(g, g_ref) < TOL


# ---- three-link planar arm: an independent numpy Jacobian formula ----

def _planar_reference(lengths, masses, grav, q):
    """``M = Σ m_k J_kᵀ J_k + I_k j_kᵀ j_k`` and ``g`` for uniform rods, from explicit kinematics."""
    n = len(q)
    phi = np.cumsum(q)
    M = np.zeros((n, n))
    g = np.zeros(n)
    for k in range(n):
        lc = lengths[k] / 2
        J = np.zeros((2, n))
        for j in range(k + 1):
            # ∂p_k/∂q_j: every segment from joint j onwards rotates
            for s in range(j, k + 1):
                reach = lengths[s] if s < k else lc
                J[:, j] += reach * np.array([-np.sin(phi[s]), np.cos(phi[s])])
        spin = np.array([1.0 if j <= k else 0.0 for j in range(n)])
        inertia = masses[k] * lengths[k] ** 2 / 12
        M += masses[k] * J.T @ J + inertia * np.outer(spin, spin)
        g += masses[k] * grav * J[1]
    return M, g


def test_three_link_arm_matches_planar_formula(builds):
    dyn = builds["three_link_arm"].dynamics
    module = _module("three_link_arm")
    qs, dqs = sample_states(dyn.robot, 100, seed=8)
    for q, dq in zip(qs, dqs):
        M, _, g, _ = _evaluate(dyn, q, dq)
        M_ref, g_ref = _planar_reference(module.LENGTHS_M, module.MASSES_KG,
                                         module.GRAVITY_M_PER_S2, q)
        assert relative_error(M, M_ref) < TOL
        assert relative_error(g, g_ref) < TOL


# ---- Christoffel: the one-Jacobian form equals the n³ textbook sum ----

@pytest.mark.parametrize("name", DESIGNS)
def test_christoffel_equals_textbook_sum(builds, name):
    dyn = builds[name].dynamics
    n = dyn.n
    M, q, dq = dyn.M, dyn.q, dyn.dq
    C_ref = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            for i in range(n):
                C_ref[k, j] += 0.5 * (ca.jacobian(M[k, j], q[i]) + ca.jacobian(M[k, i], q[j])
                                      - ca.jacobian(M[i, j], q[k])) * dq[i]
    reference = ca.Function("C_ref", [q, dq], [C_ref])
    qs, dqs = sample_states(dyn.robot, 50, seed=9)
    for qk, dqk in zip(qs, dqs):
        assert relative_error(dyn.function("C")(qk, dqk), reference(qk, dqk)) < TOL


# ---- the property check: passes on every shipped robot, fails on broken models ----

@pytest.mark.parametrize("name", DESIGNS)
def test_property_check_passes(builds, name):
    report = builds[name].properties
    assert report.passed, report.failures()
    assert report.symmetry <= 1e-13
    assert report.definiteness > 1e-4
    assert report.skew <= 1e-12
    assert report.forward_dynamics <= 1e-11
    assert report.energy_drift <= 1e-7


@pytest.mark.parametrize("breakage, failing", [
    (lambda d: dict(C=2 * d.C), ["skew-symmetric", "energy"]),
    # Ṁ - 2Cᵀ is still skew and q̇ᵀCᵀq̇ = q̇ᵀCq̇ keeps the energy: only (5) itself tells Cᵀ from C
    (lambda d: dict(C=d.C.T), ["forward dynamics"]),
    (lambda d: dict(g=-d.g), ["energy"]),
    (lambda d: dict(M=d.M + ca.vertcat(ca.horzcat(0, 0.01), ca.horzcat(0, 0))), ["symmetric"]),
    (lambda d: dict(ddq=1.01 * d.ddq), ["forward dynamics"]),
])
def test_property_check_fails_on_broken_model(builds, breakage, failing):
    dyn = builds["pendubot"].dynamics
    broken = dataclasses.replace(dyn, _cache={}, **breakage(dyn))
    report = check_properties(broken)
    failures = " | ".join(report.failures())
    assert not report.passed
    for word in failing:
        assert word in failures, failures
    with pytest.raises(VerificationError, match="fail their property check"):
        require_properties(report, "pendubot")


def test_singular_mass_matrix_is_rejected():
    """A revolute joint whose link has its mass on the axis and no inertia moves nothing."""
    arm = Link("arm", "revolute", axis=(0, 0, 1), mass=1.0, com=(0.3, 0, 0),
               inertia=((0, 0, 0), (0, 0.01, 0), (0, 0, 0.01)))
    spin = Link("spin", "revolute", axis=(1, 0, 0), mass=0.5, origin_xyz=(0.3, 0, 0),
                actuated=False)
    with pytest.raises(ModelError, match=r"mass matrix is singular .* joint 'spin' moves no mass"):
        derive(Robot("degenerate", (arm, spin)))


def test_general_placement_and_prismatic_chain_conserve_energy():
    """Rotated axes, rpy placements, off-axis centres of mass and a prismatic joint mid-chain."""
    inertia = ((0.02, 0.003, -0.001), (0.003, 0.015, 0.002), (-0.001, 0.002, 0.01))
    links = (
        Link("base", "revolute", axis=(0.2, 0.1, 1.0), mass=1.3, com=(0.1, 0.05, 0.02),
             inertia=inertia),
        Link("slide", "prismatic", axis=(1, -0.3, 0.2), mass=0.8, com=(0.03, -0.02, 0.1),
             inertia=inertia, origin_xyz=(0.3, 0.0, 0.1), origin_rpy=(0.3, -0.2, 0.5)),
        Link("tip", "revolute", axis=(0.1, 1.0, 0.0), mass=0.4, com=(0.0, 0.05, 0.2),
             inertia=inertia, origin_xyz=(0.0, 0.1, 0.25), origin_rpy=(-0.4, 0.1, 0.2),
             actuated=False),
    )
    report = check_properties(derive(Robot("general", links, gravity=(0.5, -1.0, -9.7))))
    assert report.passed, report.failures()
