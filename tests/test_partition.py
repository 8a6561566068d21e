"""Stage 3: the partition identities (6)–(12), the corrected sign of (6), the coupling check."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DESIGNS, relative_error
from pjnn_sym import Link, ModelError, Robot
from pjnn_sym.dynamics import derive
from pjnn_sym.partition import block_inverse, partition, subsystem_accelerations
from pjnn_sym.sampling import sample_states

TOL = 1e-10


@pytest.mark.parametrize("name", DESIGNS)
def test_partition_identities_hold(builds, name):
    report = builds[name].partition_report
    assert report.passed, report.failures()
    for value in (report.block_inverse, report.calS, report.subsystems, report.state_space):
        assert value < TOL


def _random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_block_inverse_6_corrected_and_printed_sign_fails(n):
    """correction (6): the printed lower-left block ``+M_b⁻¹ M_ba S_b⁻¹`` does not invert M."""
    rng = np.random.default_rng(n)
    M = _random_spd(rng, n)
    M_a, M_ab, M_ba, M_b = M[:-1, :-1], M[:-1, -1], M[-1, :-1], M[-1, -1]
    inverse = block_inverse(M_a, M_ab, M_ba, M_b)
    assert relative_error(inverse, np.linalg.inv(M)) < 1e-12
    printed = inverse.copy()
    printed[-1, :-1] *= -1.0  # the printed sign
    assert relative_error(printed, np.linalg.inv(M)) > 1e-3
    assert relative_error(printed @ M, np.eye(n)) > 1e-3


@pytest.mark.parametrize("name", DESIGNS)
def test_subsystems_9_and_10_reproduce_5(builds, name):
    """q̈ from (9) then (10) equals the forward dynamics of (5); (10) residual is zero."""
    b = builds[name]
    dyn, part = b.dynamics, b.partition
    qs, dqs = sample_states(dyn.robot, 50, seed=10)
    rng = np.random.default_rng(10)
    for q, dq in zip(qs, dqs):
        tau = rng.normal(0, 5, dyn.n - 1)
        v = part.evaluate(q, dq)
        ddq = np.array(dyn.function("ddq")(q, dq, tau)).ravel()
        assert relative_error(subsystem_accelerations(v, dq, tau), ddq) < TOL
        n_a = dyn.n - 1
        row_10 = (v["M_b"].item() * ddq[n_a] + v["C_b"].item() * dq[n_a] + v["g_b"].item()
                  + (v["M_ba"] @ ddq[:n_a]).item() + (v["C_ba"] @ dq[:n_a]).item())
        scale = abs(v["M_b"].item() * ddq[n_a]) + abs(v["g_b"].item()) + 1.0
        assert abs(row_10) < TOL * scale
        row_9 = v["calM"] @ ddq[:n_a] + v["calC_a"] @ dq[:n_a] + v["calC_b"].ravel() * dq[n_a] \
            - (tau - v["calG"].ravel())
        assert np.max(np.abs(row_9)) < TOL * (1 + np.max(np.abs(tau)))


@pytest.mark.parametrize("name", DESIGNS)
def test_calS_needs_no_inverse(builds, name):
    """Identity (docs/method.md): 𝓢 = S_b I0 M⁻¹ = [I, -M_ab M_b⁻¹]; 𝓜 = S_b is SPD."""
    b = builds[name]
    dyn, part = b.dynamics, b.partition
    n_a = dyn.n - 1
    I0 = np.hstack([np.eye(n_a), np.zeros((n_a, 1))])
    qs, dqs = sample_states(dyn.robot, 30, seed=11)
    for q, dq in zip(qs, dqs):
        v = part.evaluate(q, dq)
        M = np.array(dyn.function("M")(q))
        assert relative_error(v["calS"], v["S_b"] @ I0 @ np.linalg.inv(M)) < TOL
        assert np.all(np.linalg.eigvalsh(v["calM"]) > 0)
        assert relative_error(v["A_a"][n_a:, n_a:], -np.linalg.solve(v["calM"], v["calC_a"])) < TOL


def test_uncoupled_passive_joint_is_rejected():
    """A balanced wheel on a cart: M_ba ≡ 0, the cart cannot drive it."""
    cart = Link("cart", "prismatic", axis=(1, 0, 0), mass=2.0)
    wheel = Link("wheel", "revolute", axis=(0, 1, 0), mass=0.5,
                 inertia=((0.01, 0, 0), (0, 0.02, 0), (0, 0, 0.01)), actuated=False)
    dyn = derive(Robot("balanced_wheel", (cart, wheel)))
    with pytest.raises(ModelError, match=r"robot\.links\[1\] \(wheel\): the passive joint has no "
                       r"inertial coupling .* cannot control it"):
        partition(dyn)


def test_coupling_check_tells_coupled_from_uncoupled_rotors():
    """A rotor spinning about the arm's own axis couples (M_ba = I_zz of the rotor); a rotor
    spinning about a radial axis through its centre of mass does not (M_ba ≡ 0)."""
    arm = Link("arm", "revolute", axis=(0, 0, 1), mass=1.0, com=(0.2, 0, 0),
               inertia=((0, 0, 0), (0, 0.01, 0), (0, 0, 0.01)))
    inertia = ((0.001, 0, 0), (0, 0.001, 0), (0, 0, 0.002))
    coaxial = Link("rotor", "revolute", axis=(0, 0, 1), mass=0.3, inertia=inertia, actuated=False)
    part = partition(derive(Robot("rotor_coaxial", (arm, coaxial))))
    assert part.evaluate(np.zeros(2), np.zeros(2))["M_ba"].item() == pytest.approx(0.002, rel=1e-12)
    radial = Link("rotor", "revolute", axis=(1, 0, 0), mass=0.3, inertia=inertia, actuated=False)
    with pytest.raises(ModelError, match="no inertial coupling"):
        partition(derive(Robot("rotor_radial", (arm, radial))))
