"""The rail supervisor (pjnn_sym/supervisor.py, docs/rail.md): its stopping room in closed form,
the invariant it is built on (a joint braked by it stops inside its travel), the generated C
with it equals its CasADi Function and the independent numpy controller, and bad options are
refused by name."""

from __future__ import annotations

import dataclasses
import json
import subprocess

import casadi as ca
import numpy as np
import pytest

from conftest import random_inputs, relative_error
from pjnn_sym import ValidationError, codegen
from pjnn_sym.controller import design_controller, make_controller_config
from pjnn_sym.numpy_reference import reference_step
from pjnn_sym.sampling import sample_states
from pjnn_sym.supervisor import RailGuard, guarded_lean, rail_guard, rail_options, stopping_room

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
RAIL = {"max_lean": 0.4, "reaction": 0.5, "band": 0.2, "margin": 0.05}


@pytest.fixture(scope="module")
def guarded(builds):
    """The shipped cart: its outer loop has the supervisor (designs/cart_pendulum.py)."""
    return builds["cart_pendulum"]


@pytest.fixture(scope="module")
def unguarded(guarded):
    """The shipped cart's controller without the supervisor."""
    config = guarded.design.controller
    return design_controller(guarded.design, guarded.mechanics, guarded.reference,
                             dataclasses.replace(config, outer_loop=dict(config.outer_loop,
                                                                         rail=None)))


def _guard(brake=2.0, reaction=0.5, band=0.3, max_lean=0.3, per_lean=9.81):
    return RailGuard((0,), (-1.45,), (1.45,), (per_lean,), (brake,), max_lean, reaction, band)


def test_defaults_are_the_documented_ones(guarded):
    """The defaults are what the shipped cart spells out."""
    assert rail_options({}, 0.1) == pytest.approx(RAIL)
    assert guarded.design.controller.outer_loop["rail"] == pytest.approx(RAIL)
    assert guarded.controller.rail is not None


def test_stopping_room_in_closed_form():
    """``h⁺ = hi - q - v T - v²/(2b)`` moving up, ``h⁻ = q - lo + v T`` then (and the
    mirror): moving away from an end adds room."""
    g = _guard()
    lo, hi = stopping_room(g, 0, 0.4, 1.2)
    assert float(hi) == pytest.approx(1.45 - 0.4 - 1.2 * 0.5 - 1.2 ** 2 / 4.0, rel=1e-15)
    assert float(lo) == pytest.approx(0.4 + 1.45 + 1.2 * 0.5, rel=1e-15)
    lo, hi = stopping_room(g, 0, -0.4, -1.2)
    assert float(lo) == pytest.approx(1.45 - 0.4 - 1.2 * 0.5 - 1.2 ** 2 / 4.0, rel=1e-15)
    assert float(hi) == pytest.approx(1.45 + 0.4 + 1.2 * 0.5, rel=1e-15)


@pytest.mark.parametrize("room, bound", [(0.6, 0.3), (0.3, 0.3), (0.15, 0.0), (0.0, -0.3),
                                         (-0.5, -0.3)])
def test_lean_bound_falls_linearly_over_the_band(room, bound):
    """A lean of +0.3 (toward the upper end) is let through with the band of room left and
    turned into a full brake (-0.3) with none; the lower end's bound does not act here."""
    g = _guard()
    q = 1.45 - room  # at rest: the room is the distance to the guarded end
    lean = float(guarded_lean(g, 0.3, [q], [0.0]))
    assert lean == pytest.approx(bound, abs=1e-15)
    # a lean toward the far end is never bounded by the near end
    assert float(guarded_lean(g, -0.3, [q], [0.0])) == pytest.approx(-0.3, abs=1e-15)


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1])
@pytest.mark.parametrize("speed", [0.5, 1.0, 1.6])
def test_a_braked_joint_stops_inside_its_travel(speed, delay):
    """The invariant the supervisor is built on: a joint ``q̈ = c λ(t - d)`` whose outer loop
    always leans it toward the upper end (+λ_max), starting with room ``h⁺ >= band``, never
    passes the guarded end, for an actuation delay ``d`` up to a fifth of ``T``; the brake it
    uses is all of ``c λ_max`` (the model's ``b`` is that less the plan's acceleration, here 0).
    Its limit, measured: with ``d = T/2`` the bound rings and overruns by 2.5 cm, with
    ``0.7 T`` by 37 cm (docs/rail.md)."""
    g = _guard(brake=0.3 * 9.81)
    dt = 1e-3
    lag = int(round(delay / dt))
    # start exactly at the band's edge, moving up
    q = 1.45 - g.band - speed * g.reaction - speed ** 2 / (2 * g.brake[0])
    v, queue, top = speed, [0.0] * lag, -np.inf
    for _ in range(20000):
        lean = float(guarded_lean(g, g.max_lean, [q], [v]))
        queue.append(lean)
        applied = queue.pop(0)
        v += dt * g.per_lean[0] * applied
        q += dt * v
        top = max(top, q)
    assert top <= 1.45, (speed, delay, top)
    start = 1.45 - g.band - speed * g.reaction - speed ** 2 / (2 * g.brake[0])
    assert top - start > speed * g.reaction  # it used the room: not a brake from afar
    assert abs(v) < 1.0  # and the outer loop's push is held off at the end, not reversed


def test_guarded_step_equals_independent_implementation(guarded, unguarded):
    """At 200 random points (the cart up to ±2 m and ±2 m/s: the bound inactive, partial and a
    full brake), the controller with the supervisor equals the numpy controller of
    docs/method.md and docs/rail.md."""
    c = guarded.controller
    rng = np.random.default_rng(11)
    worst_x = worst_tau = 0.0
    active = 0
    for _ in range(200):
        xc = c.xc0.copy()
        xc[:6] += rng.normal(0, [0.5, 0.5, 0.5, 0.5, 0.1, 0.3])
        x = np.array([rng.uniform(-2, 2), rng.normal(0, 0.1), rng.uniform(-2, 2),
                      rng.normal(0, 0.5)])
        t = rng.uniform(0, 40)
        xc_next, tau = (np.array(v).ravel() for v in c.step(xc, x, t))
        ref_xc, ref_tau = reference_step(guarded, c, xc, x, t)
        plain_xc, _ = reference_step(guarded, unguarded, xc, x, t)
        active += not np.allclose(plain_xc[4:6], ref_xc[4:6], rtol=0, atol=1e-12)
        worst_x = max(worst_x, np.max(np.abs(xc_next - ref_xc) / (1 + np.abs(ref_xc))))
        worst_tau = max(worst_tau, float(np.abs(tau[0] - ref_tau) / (1 + abs(ref_tau))))
    assert worst_x < 1e-12 and worst_tau < 1e-12, (worst_x, worst_tau)
    assert 20 <= active <= 180, active  # both sides of the bound were exercised


def test_guarded_c_equals_casadi_and_compiles_in_float(guarded, tmp_path):
    """The supervisor is generated into the same C: it builds warning-free (double and float)
    and its step equals the CasADi Function at 300 seeded inputs; the manifest states its
    numbers."""
    folder = codegen.generate(guarded)
    path = codegen.write(folder, tmp_path / "cart_pendulum")
    result = subprocess.run(["make", "-s", "-C", str(path), "CFLAGS=-O2 " + " ".join(STRICT)],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    for source in sorted(path.glob("*.c")):
        out = subprocess.run(["gcc", *STRICT, "-Dcasadi_real=float", "-Wdouble-promotion",
                              "-O2", "-c", str(source), "-o", str(tmp_path / "x.o")],
                             capture_output=True, text=True)
        assert out.returncode == 0 and out.stderr == "", (source.name, out.stderr)
    rng = np.random.default_rng(5)
    qs, dqs = sample_states(guarded.dynamics.robot, 300, seed=5)
    step = next(fn for fn in folder.functions if fn.name() == "cart_pendulum_controller_step")
    compiled = ca.external(step.name(), str(path / "libcart_pendulum.so"))
    worst = 0.0
    for q, dq in zip(qs, dqs):
        args = random_inputs(step, rng, q, dq)
        args[0] = guarded.controller.xc0
        for expected, actual in zip(step.call(args), compiled.call(args)):
            worst = max(worst, relative_error(actual, expected))
    assert worst < 1e-12, worst
    rail = json.loads((path / "manifest.json").read_text())["controller"]["outer_loop"]["rail"]
    assert rail["joints"] == ["cart"] and rail["hi"] == [1.45] and rail["lo"] == [-1.45]
    plan_accel = float(np.max(np.abs(guarded.plan.v[:, 0])))
    assert rail["brake"][0] == pytest.approx(0.4 * 9.81 - plan_accel, rel=1e-9)


@pytest.mark.parametrize("rail, field", [
    ({"max_lean": 0.05}, "controller.outer_loop.rail.max_lean"),  # below the outer loop's
    ({"band": 0.0}, "controller.outer_loop.rail.band"),
    ({"reaction": -1}, "controller.outer_loop.rail.reaction"),
    ({"margin": -0.1}, "controller.outer_loop.rail.margin"),
    ({"speed": 1}, "controller.outer_loop.rail"),
    ({"max_lean": True}, "controller.outer_loop.rail.max_lean")])
def test_bad_rail_options_are_rejected_by_name(rail, field):
    with pytest.raises(ValidationError) as info:
        make_controller_config(2, {"dt": 0.001, "outer_loop": {"omega": 1.0, "rail": rail}})
    assert info.value.field == field


@pytest.mark.parametrize("change, field, words", [
    (dict(rail={"max_lean": 0.1}), "controller.outer_loop.rail.max_lean", "could hardly brake"),
    (dict(rail={"margin": 0.6}), "controller.outer_loop.rail", "outside its guarded travel"),
    (dict(rail={"margin": 2.0}), "controller.outer_loop.rail.margin", "leaves no travel"),
    (dict(position=None), "controller.outer_loop.rail", "no actuated joint to guard")])
def test_a_rail_the_plan_or_the_lean_cannot_keep_is_refused(guarded, change, field, words):
    """The largest lean must out-brake the plan's own acceleration by 10 % (1.05 m/s² for the
    cart: 0.1 rad gives 0.98), the plan must stay inside the guarded travel (it swings ±1.06 m), and
    a rail needs a travel limit."""
    part, plan = guarded.partition, guarded.plan
    from pjnn_sym.controller import outer_lean_gain
    options = rail_options(change.get("rail", {}), 0.1)
    position = change.get("position", guarded.design.limits.position)
    with pytest.raises(ValidationError) as info:
        rail_guard(options, position, outer_lean_gain(part, plan.q0), plan.q_ad, plan.v,
                   guarded.design.robot.joint_names)
    assert info.value.field == field and words in str(info.value)


def test_a_joint_leaned_the_other_way_is_guarded_the_same():
    """With ``per_lean < 0`` (a lean of +λ moves the joint toward its lower end, as on the
    gantry) the bounds are the mirror: the same joint, its coordinate flipped, gets the same
    lean at 2000 random states (|v| <= 3 m/s: on this 2.9 m travel the two ends cannot conflict
    below 3.03 m/s); and where both ends ask for a brake the bound on +λ holds."""
    rng = np.random.default_rng(3)
    plus, minus = _guard(), _guard(per_lean=-9.81)
    braked = 0
    for _ in range(2000):
        q, v, lean = rng.uniform(-2, 2), rng.uniform(-3, 3), rng.uniform(-0.4, 0.4)
        a = float(guarded_lean(plus, lean, [q], [v]))
        b = float(guarded_lean(minus, lean, [-q], [-v]))
        assert b == pytest.approx(a, abs=1e-12), (q, v, lean)
        braked += a != pytest.approx(float(np.clip(lean, -0.3, 0.3)), abs=1e-12)
    assert 200 < braked < 1800, braked
    short = RailGuard((0,), (-0.1,), (0.1,), (9.81,), (2.0,), 0.3, 0.5, 0.3)
    # at rest in the middle of a 0.2 m travel each end has 0.1 m of its 0.3 m band: the upper
    # end asks for λ <= -0.1, the lower for λ >= +0.1; the cap on +λ holds, whatever the lean
    for lean in (0.3, 0.0, -0.3):
        assert float(guarded_lean(short, lean, [0.0], [0.0])) == pytest.approx(-0.1, abs=1e-15)


def test_report_states_the_supervisor(guarded):
    from pjnn_sym.report import supervisor_line
    line = supervisor_line(guarded.controller.rail, guarded.dynamics.robot.joint_names)
    assert "cart can stop inside [-1.45, 1.45]" in line and "band 0.2" in line
    assert "±0.4" in line and "reaction 0.5 s" in line
