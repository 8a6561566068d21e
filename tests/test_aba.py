"""The articulated-body forward dynamics against the Lagrangian one and Pinocchio."""

from __future__ import annotations

import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS, relative_error
from pjnn_sym import Robot
from pjnn_sym.aba import (articulated_body, forward_dynamics, inverse_dynamics_kernel,
                          model_functions, model_mismatch, recursive_model)
from pjnn_sym.dynamics import derive
from pjnn_sym.examples import planar_chain  # the benchmarks' chain: one definition
from pjnn_sym.urdf import robot_from_urdf
from test_urdf import _pinocchio_q  # continuous joints as (cos, sin)

DATA = Path(__file__).resolve().parent / "data" / "urdf"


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


def _model_against_closed_forms(robot: Robot, states: int = 40) -> dict:
    """Worst relative difference of the recursive M, C, g from the Lagrangian closed forms."""
    d = derive(robot, samples=4)
    recursive = recursive_model(robot, "r")
    closed = ca.Function("closed", [d.q, d.dq], [d.M, d.C, d.g])
    rng = np.random.default_rng(12)
    span = np.array([np.pi if link.is_revolute else 1.0 for link in robot.links])
    ours = {"M": [], "C": [], "g": []}
    theirs = {"M": [], "C": [], "g": []}
    for _ in range(states):
        q, dq = rng.uniform(-1, 1, robot.n) * span, rng.normal(0, 2, robot.n)
        M, C, g = (np.array(v) for v in closed(q, dq))
        theirs["M"].append(M)
        theirs["C"].append(C)
        theirs["g"].append(g.ravel())
        ours["M"].append(np.array(recursive["mass_matrix"](q)))
        ours["C"].append(np.array(recursive["coriolis"](q, dq)))
        ours["g"].append(np.array(recursive["gravity"](q)).ravel())
    return {key: relative_error(np.array(ours[key]), np.array(theirs[key])) for key in ours}


@pytest.mark.parametrize("name", DESIGNS)
def test_recursive_model_equals_the_lagrangian_closed_forms(designs, name):
    """The kernel's columns are M and the Christoffel C of the Lagrangian (a second method:
    spatial-vector recursion against ∂²T/∂q̇² and Christoffel symbols of ∂M/∂q)."""
    errors = _model_against_closed_forms(designs[name].robot)
    print(f"\n{name}: recursive vs closed form, " + ", ".join(f"{k} {v:.1e}"
                                                           for k, v in errors.items()))
    assert max(errors.values()) <= 1e-10, errors


@pytest.mark.parametrize("robot", [robot_from_urdf(DATA / "arm4.urdf", "wrist-roll"),
                                   robot_from_urdf(DATA / "gantry3.urdf", "swing"),
                                   planar_chain(8)], ids=["arm4", "gantry3", "chain8"])
def test_recursive_model_on_rotated_frames_prismatic_joints_and_chains(robot):
    errors = _model_against_closed_forms(robot)
    assert max(errors.values()) <= 1e-10, errors


def test_kernel_is_pinocchios_rnea():
    """kernel(q, q̇, q̇, q̈, 1) is the inverse dynamics M q̈ + C q̇ + g (against Pinocchio's rnea
    on arm4.urdf: rotated frames, a continuous joint; independent code and parser)."""
    pin = pytest.importorskip("pinocchio")
    path = DATA / "arm4.urdf"
    robot = robot_from_urdf(path, "wrist-roll")
    kernel = inverse_dynamics_kernel(robot)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    assert model.nv == robot.n
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(30):
        q, dq, ddq = rng.uniform(-2, 2, robot.n), rng.normal(size=robot.n), rng.normal(size=robot.n)
        ours = np.array(kernel(q, dq, dq, ddq, 1)).ravel()
        theirs = pin.rnea(model, data, _pinocchio_q(model, q), dq, ddq)
        worst = max(worst, relative_error(ours, theirs))
    print(f"\narm4: kernel vs Pinocchio rnea {worst:.1e}")
    assert worst <= 1e-10


def test_model_functions_pick_the_recursion_only_where_it_halves_the_code(designs):
    """auto: the shipped designs keep the closed forms, the 8-link chain takes the kernel;
    an explicit choice is honoured either way."""
    for name, design in designs.items():
        d = derive(design.robot, samples=2)
        assert model_functions(d, name)[1] == "closed_form", name
    d = derive(planar_chain(8), samples=2)
    functions, method = model_functions(d, "chain8")
    assert method == "recursive"
    assert all(fn.is_a("MXFunction") for fn in functions.values())
    d = derive(designs["cart_pendulum"].robot, samples=2)
    assert model_functions(d, "cart", "recursive")[1] == "recursive"
    assert model_functions(d, "cart", "closed_form")[1] == "closed_form"


def test_recursive_c_compiles_and_equals_the_closed_forms(tmp_path):
    """The generated C of the recursive model (with the ideal gains that call it), compiled and
    loaded by casadi.external, against the Lagrangian closed forms at seeded states; and the
    C is smaller than the closed forms' for the 8-link chain."""
    from pjnn_sym import make_design
    from pjnn_sym.codegen import generate
    from pjnn_sym.gains import gains_from_parts
    from pjnn_sym.pipeline import build

    robot = planar_chain(8)
    folders = {model: generate(build(make_design("chain8", robot, codegen={"model": model})))
               for model in ("recursive", "closed_form")}
    assert len(folders["recursive"].files["chain8.c"]) < \
        0.6 * len(folders["closed_form"].files["chain8.c"])
    source = tmp_path / "chain8.c"
    source.write_bytes(folders["recursive"].files["chain8.c"])
    library = tmp_path / "libchain8.so"
    subprocess.run(["cc", "-O1", "-fPIC", "-shared", str(source), "-o", str(library), "-lm"],
                   check=True)
    compiled = {fn: ca.external(f"chain8_{fn}", str(library))
                for fn in ("mass_matrix", "coriolis", "gravity", "ideal_gains")}
    d = derive(robot, samples=2)
    closed = ca.Function("closed", [d.q, d.dq], [d.M, d.C, d.g])
    gains = gains_from_parts(7)
    rng = np.random.default_rng(14)
    worst = 0.0
    for _ in range(10):
        q, dq = rng.uniform(-3, 3, 8), rng.normal(size=8)
        M, C, g = closed(q, dq)
        A = rng.normal(size=(7, 7))
        Md, Kd, Cd = A @ A.T + np.eye(7), rng.normal(size=(7, 7)), rng.normal(size=(7, 7))
        pairs = [(compiled["mass_matrix"](q), M), (compiled["coriolis"](q, dq), C),
                 (compiled["gravity"](q), g)]
        pairs += list(zip(compiled["ideal_gains"](q, dq, Md, Kd, Cd),
                          gains(M, C, g, Md, Kd, Cd)))
        worst = max(worst, *(relative_error(np.array(a), np.array(b)) for a, b in pairs))
    print(f"\nchain8 recursive C vs closed forms: {worst:.1e}")
    assert worst <= 1e-10


@pytest.mark.parametrize("codegen, message", [
    (dict(model="fast"), r"codegen.model: 'fast' is not a known option; expected one of 'auto', "
                         r"'closed_form', 'recursive'"),
    (dict(model=1), r"codegen.model: 1 is not a string"),
    (dict(models="auto"), r"codegen: unknown option\(s\) 'models'"),
    ("recursive", r"codegen: 'recursive' is not a mapping"),
])
def test_codegen_option_is_validated(codegen, message):
    from pjnn_sym import make_design
    from pjnn_sym.errors import ValidationError

    with pytest.raises(ValidationError, match=message):
        make_design("chain3", planar_chain(3), codegen=codegen)


def test_model_mismatch_finds_a_wrong_model(designs):
    """The report's check of the recursive model: ~0 for the kernel, large for a model of
    another robot (the cart with 10 % more pole mass) or one matrix off by 1e-6."""
    from dataclasses import replace

    robot = designs["cart_pendulum"].robot
    d = derive(robot, samples=2)
    right = recursive_model(robot, "r")
    assert model_mismatch(d, right) <= 1e-12
    heavier = replace(robot, links=(robot.links[0],
                                    replace(robot.links[1], mass=robot.links[1].mass * 1.1)))
    assert model_mismatch(d, recursive_model(heavier, "r")) >= 1e-3
    q, dq = ca.MX.sym("q", 2), ca.MX.sym("dq", 2)
    nudged = dict(right, coriolis=ca.Function("c", [q, dq], [right["coriolis"](q, dq) * (1 + 1e-6)]))
    assert 1e-7 <= model_mismatch(d, nudged) <= 1e-5


@pytest.mark.slow
def test_manifest_records_the_model_form():
    from pjnn_sym import make_design
    from pjnn_sym.codegen import generate
    from pjnn_sym.pipeline import build
    import json

    for n, model, expected in ((8, "auto", "recursive"), (3, "auto", "closed_form"),
                               (3, "recursive", "recursive"), (8, "closed_form", "closed_form")):
        folder = generate(build(make_design(f"chain{n}", planar_chain(n),
                                            codegen={"model": model})))
        manifest = json.loads(folder.files["manifest.json"])
        assert manifest["codegen"] == {"model": model, "model_functions": expected}, (n, model)
        doc = manifest["functions"][f"chain{n}_coriolis"]["doc"]
        assert ("Newton-Euler" in doc) == (expected == "recursive"), doc


def test_build_refuses_a_recursive_model_that_disagrees(monkeypatch):
    """The pipeline checks the recursive form before anything is generated from it."""
    import pjnn_sym.pipeline as pipeline
    from pjnn_sym import make_design
    from pjnn_sym.errors import VerificationError

    design = make_design("chain3", planar_chain(3), codegen={"model": "recursive"})
    assert pipeline.build(design).model_error <= 1e-12
    monkeypatch.setattr(pipeline, "model_mismatch", lambda *_: 1e-6)
    with pytest.raises(VerificationError, match="recursive M, C, g differ from the closed forms"):
        pipeline.build(design)
