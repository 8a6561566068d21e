"""The articulated-body forward dynamics (issue 7) against the Lagrangian one and Pinocchio."""

from __future__ import annotations

import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS, ROOT, relative_error
from pjnn_sym import Robot
from pjnn_sym.aba import articulated_body, forward_dynamics
from pjnn_sym.dynamics import derive
from pjnn_sym.urdf import robot_from_urdf

DATA = Path(__file__).resolve().parent / "data" / "urdf"
sys.path.insert(0, str(ROOT / "benchmarks"))
from peers import planar_chain  # noqa: E402  (the benchmark's chain: one definition)


def _against_lagrangian(robot: Robot, states: int = 60) -> float:
    d = derive(robot, samples=4)
    tau = ca.SX.sym("tau", robot.n)
    aba = ca.Function("aba", [d.q, d.dq, tau], [articulated_body(robot, d.q, d.dq, tau)])
    # the Lagrangian side: M q̈ = τ - C q̇ - g solved by LU on the numbers (independent of LDLᵀ)
    parts = ca.Function("parts", [d.q, d.dq], [d.M, d.C, d.g])
    rng = np.random.default_rng(11)
    ours, theirs = [], []
    for _ in range(states):
        q, dq, f = rng.uniform(-np.pi, np.pi, robot.n), rng.normal(size=robot.n), \
            rng.normal(size=robot.n)
        M, C, g = (np.array(v) for v in parts(q, dq))
        ours.append(np.array(aba(q, dq, f)).ravel())
        theirs.append(np.linalg.solve(M, f - C @ dq - g.ravel()))
    return relative_error(np.array(ours), np.array(theirs))


@pytest.mark.parametrize("name", DESIGNS)
def test_aba_equals_the_lagrangian_forward_dynamics(designs, name):
    error = _against_lagrangian(designs[name].robot)
    print(f"\n{name}: ABA vs M⁻¹(τ - C q̇ - g), worst relative {error:.2e}")
    assert error <= 1e-10


@pytest.mark.parametrize("path, passive", [(DATA / "arm4.urdf", "wrist-roll"),
                                           (DATA / "gantry3.urdf", "swing")])
def test_aba_on_urdfs_with_rotated_frames_and_prismatic_joints(path, passive):
    error = _against_lagrangian(robot_from_urdf(path, passive))
    assert error <= 1e-10, error


@pytest.mark.parametrize("n", [2, 4, 8])
def test_aba_on_planar_chains_and_against_pinocchio(n):
    """Also against Pinocchio's aba on the same chain built in Pinocchio (independent code)."""
    pin = pytest.importorskip("pinocchio")
    robot = planar_chain(n)
    assert _against_lagrangian(robot) <= 1e-9
    model = pin.Model()
    parent = 0
    for i, link in enumerate(robot.links):
        placement = pin.SE3(np.eye(3), np.array(link.origin_xyz))
        parent = model.addJoint(parent, pin.JointModelRY(), placement, link.name)
        model.appendBodyToJoint(parent, pin.Inertia(link.mass, np.array(link.com),
                                                    np.array(link.inertia)), pin.SE3.Identity())
    data = model.createData()
    q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
    aba = ca.Function("aba", [q, dq, tau], [articulated_body(robot, q, dq, tau)])
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(40):
        x, v, f = rng.uniform(-3, 3, n), rng.normal(size=n), rng.normal(size=n)
        theirs = pin.aba(model, data, x, v, f)
        worst = max(worst, relative_error(np.array(aba(x, v, f)).ravel(), theirs))
    print(f"\nchain{n}: ABA vs Pinocchio aba, worst relative {worst:.2e}")
    assert worst <= 1e-10


def test_forward_dynamics_picks_the_cheaper_method(designs):
    """The cart-pendulum keeps LDLᵀ (fewer operations), the 8-link chain takes the recursion."""
    for robot, expected in ((designs["cart_pendulum"].robot, "ldl"), (planar_chain(8), "aba")):
        d = derive(robot, samples=2)
        tau = ca.SX.sym("tau", robot.n)
        _, method = forward_dynamics(d, d.q, d.dq, tau)
        assert method == expected, (robot.name, method)
