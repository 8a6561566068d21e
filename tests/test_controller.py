"""Stage 'honn' (controller): the discrete-time controller equals an independent numpy
implementation (pjnn_sym/numpy_reference.py) of (13), (32), (36), (37), (45), (47), (50) and the
readings of docs/method.md; the weight laws are still at zero error; P_m and P_W solve their
Lyapunov equations; the layout of xc matches the manifest; bad options are rejected before
anything is written."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from conftest import ROOT
from pjnn_sym import Link, Robot, ValidationError, make_design, rod_inertia
from pjnn_sym.controller import design_controller, make_controller_config
from pjnn_sym.design import Limits
from pjnn_sym.numpy_reference import reference_step
from pjnn_sym import controller as controller_module
from pjnn_sym.cli import main
from pjnn_sym.pipeline import build
from pjnn_sym.study import Scenario, run_study
from pjnn_sym.supervisor import rail_options


@pytest.fixture(scope="module")
def cart(builds):
    return builds["cart_pendulum"]


def _random_controller_state(c, rng):
    xc = c.xc0.copy()
    xc[:6] += rng.normal(0, [0.5, 0.5, 0.5, 0.5, 0.1, 0.3])
    xc[6:] *= 1 + rng.normal(0, 0.05, xc.size - 6)
    return xc


@pytest.mark.parametrize("robust, regressors, law, outer", [
    ("sat", "state", "paper", True), ("sgn", "state", "paper", True),
    ("sat", "deviation", "paper", True), ("sat", "deviation", "gradient", True),
    ("sat", "deviation", "paper", False), ("sat", "deviation", "paper", "no predict"),
    ("sat", "deviation", "paper", "rail")])
def test_step_equals_independent_implementation(cart, robust, regressors, law, outer):
    """At 60 random points, where the outer loop's lean is both inside and at its clip."""
    config = dataclasses.replace(cart.design.controller, robust=robust, regressors=regressors,
                                 law=law, gamma=dict(cart.design.controller.gamma, **(
                                     dict(K=1e3, L=1e3, T=1e3, G=1e3) if law == "gradient"
                                     else {})),
                                 outer_loop=None if outer is False else dict(
                                     cart.design.controller.outer_loop,
                                     predict=outer in (True, "rail"),
                                     rail=rail_options({}, 0.1) if outer == "rail" else None))
    c = cart.controller if config == cart.controller.config else \
        design_controller(cart.design, cart.mechanics, cart.reference, config)
    rng = np.random.default_rng(7)
    worst_x = worst_tau = 0.0
    for _ in range(60):
        xc = _random_controller_state(c, rng)
        x = rng.normal(0, [1.0, 0.15, 1.0, 0.5])
        t = rng.uniform(-1, 23)
        xc_next, tau = (np.array(v).ravel() for v in c.step(xc, x, t))
        ref_xc, ref_tau = reference_step(cart, c, xc, x, t)
        worst_x = max(worst_x, np.max(np.abs(xc_next - ref_xc) / (1 + np.abs(ref_xc))))
        worst_tau = max(worst_tau, float(np.abs(tau[0] - ref_tau) / (1 + abs(ref_tau))))
    assert worst_x < 1e-12 and worst_tau < 1e-12, (worst_x, worst_tau)


def test_outer_loop_leans_the_target_by_one_over_g(cart):
    """The lean gain ``-M_ba/(∂g_b/∂q_b)`` of the cart-pendulum at θ = 0 is ``m l/(m g l) = 1/g``,
    the settling velocity of a uniform rod ``Δẋ = (4l/3) δθ̇ + g (k2 δθ + δθ̇)/k1``; the
    controller's target signal is ``q_bd + clip((-ω² δx - 2ζω (δẋ + Δẋ))/g, ±max_lean)``
    (without the rail supervisor, which bounds it further: tests/test_supervisor.py)."""
    config = cart.design.controller
    c = design_controller(cart.design, cart.mechanics, cart.reference, dataclasses.replace(
        config, outer_loop=dict(config.outer_loop, rail=None)))
    options = c.config.outer_loop
    assert options["predict"] is True
    g = float(np.linalg.norm(cart.design.robot.gravity))
    target = cart.design.reference.target
    k1, k2, half = target.k1, target.k2, 0.18
    # both are kept to 10 significant digits (pjnn_sym.ledger): closed forms to 1e-9
    assert controller_module.outer_lean_gain(cart.partition, cart.plan.q0)[0] == \
        pytest.approx(1.0 / g, rel=1e-9)
    V = controller_module.settling_velocity(cart.partition, cart.plan.q0, target)
    assert np.allclose(V, [[g * k2 / k1, 4 * half / 3 + g / k1]], rtol=1e-9, atol=0)
    fn = target.function()
    names = list(c.signal_names)
    rng = np.random.default_rng(11)
    clipped = 0
    for _ in range(40):
        t = rng.uniform(0.0, 20.0)
        dev = rng.normal(0.0, [0.6, 0.6, 0.02, 0.1])
        q_bd, dq_bd = (float(v) for v in fn(t)[:2])
        x_plan = np.interp(t, cart.plan.t, cart.plan.q_ad[:, 0])
        v_plan = np.interp(t, cart.plan.t, cart.plan.dq_ad[:, 0])
        x = np.array([x_plan + dev[0], q_bd + dev[2], v_plan + dev[1], dq_bd + dev[3]])
        sig = np.array(c.monitor(c.xc0, x, t)).ravel()
        settle = 4 * half / 3 * dev[3] + g * (k2 * dev[2] + dev[3]) / k1
        lean = (-options["omega"] ** 2 * dev[0]
                - 2 * options["zeta"] * options["omega"] * (dev[1] + settle)) / g
        clipped += abs(lean) > options["max_lean"]
        expected = q_bd + np.clip(lean, -options["max_lean"], options["max_lean"])
        assert sig[names.index("q_bd")] == pytest.approx(expected, abs=1e-9)
    assert 0 < clipped < 40


def test_generator_acceleration_is_bounded_by_the_actuator(cart):
    """v̂ is clipped to τ_max / M_a,ii = 20 N / (M + m) for the cart carrying the pole; the same
    controller without the bound gives the unclipped v̂ (same weights, states and laws)."""
    c = cart.controller
    a_max = 20.0 / (2.4 + 0.23)
    assert controller_module.accel_bound(c.config, cart.design.limits.effort, cart.partition,
                                         cart.plan.q0) == pytest.approx([a_max], rel=1e-12)
    assert c.a_max == pytest.approx([a_max], rel=1e-12)  # the bound the controller was built with
    free = design_controller(cart.design, cart.mechanics, cart.reference,
                             dataclasses.replace(c.config, accel_limit=None))
    assert free.a_max is None
    names = list(c.signal_names)
    rng = np.random.default_rng(5)
    beyond = 0
    for _ in range(60):
        xc = _random_controller_state(c, rng)
        x = rng.normal(0, [0.3, 0.2, 1.0, 2.0])
        t = rng.uniform(0, 20)
        bounded = np.array(c.monitor(xc, x, t)).ravel()[names.index("v_hat")]
        raw = np.array(free.monitor(xc, x, t)).ravel()[names.index("v_hat")]
        beyond += abs(raw) > a_max
        assert bounded == pytest.approx(np.clip(raw, -a_max, a_max), abs=1e-12)
    assert 5 <= beyond < 60, beyond


def test_plan_beyond_the_actuators_acceleration_is_rejected(cart):
    """A 2 N cart drive gives 0.76 m/s²; the plan needs 1.05 m/s²: refused before any file."""
    from pjnn_sym import ModelError
    weak = dataclasses.replace(cart, design=dataclasses.replace(
        cart.design, limits=Limits((2.0,), cart.design.limits.position)))
    with pytest.raises(ModelError, match=r"accelerates actuated joint 'cart' by up to 1\.0[0-9]*, "
                                         r"beyond the 0\.76[0-9]* its actuator limit gives"):
        design_controller(weak.design, weak.mechanics, weak.reference, cart.design.controller)


def test_start_state_checks_the_measurement(cart):
    with pytest.raises(ValidationError, match=r"x: has shape \(3,\)"):
        cart.controller.start_state([0.0, 0.0, 0.0])


@pytest.mark.parametrize("value, message", [
    ("fast", r"controller\.accel_limit: 'fast'; expected \"auto\", None, or 1 accelerations"),
    ([1.0, 2.0], r"controller\.accel_limit: \[1\.0, 2\.0\]"),
    ([-1.0], r"controller\.accel_limit\[0\]: -1\.0 m/s² or rad/s² is not positive"),
    ({7.6: "x"}, r"controller\.accel_limit: \{7\.6: 'x'\}"),
])
def test_bad_accel_limit_is_rejected(value, message):
    with pytest.raises(ValidationError, match=message):
        make_controller_config(2, dict(dt=0.001, accel_limit=value))


@pytest.mark.parametrize("outer, message", [
    (dict(zeta=1.0), r"controller\.outer_loop\.omega: is missing"),
    (dict(omega=-1.0), r"controller\.outer_loop\.omega: -1\.0 1/s is not positive"),
    (dict(omega=1.0, gain=2.0), r"controller\.outer_loop: unknown option\(s\) 'gain'"),
    (dict(omega=1.0, max_lean=0.0), r"controller\.outer_loop\.max_lean"),
    (dict(omega=1.0, predict="yes"), r"controller\.outer_loop\.predict: 'yes' is not a bool"),
])
def test_bad_outer_loop_is_rejected(outer, message):
    with pytest.raises(ValidationError, match=message):
        make_controller_config(2, dict(dt=0.001, outer_loop=outer))


def test_outer_loop_needs_gravity_on_the_passive_joint(cart):
    from pjnn_sym.dynamics import derive
    from pjnn_sym.partition import partition

    robot = dataclasses.replace(cart.design.robot, gravity=(0.0, 0.0, 0.0))
    with pytest.raises(ValidationError, match=r"controller\.outer_loop: needs gravity acting on "
                                              r"the passive joint"):
        controller_module.outer_lean_gain(partition(derive(robot)), np.zeros(2))


def test_deviation_regressors_give_the_ideal_controllers_force(cart):
    """The identity behind ``regressors="deviation"``: with the ideal gains (26)–(27),
    ``K [q_a - q_m; q̇_a] + T (r_m - K_d q_m) = K q̄_a + T r_m`` at random states, references and
    LQR gains (the position columns of K are -T K_d); a K whose position columns were not -T K_d
    (here: K with its sign flipped) would differ by ~|K_1 q_m|."""
    from pjnn_sym.gains import ideal_gains

    fn = ideal_gains(cart.partition).function()
    rng = np.random.default_rng(3)
    worst, flipped = 0.0, np.inf
    for _ in range(50):
        q, dq = rng.normal(0, [2.0, 0.3]), rng.normal(0, [1.0, 1.0])
        Md, Kd, Cd = rng.uniform(0.5, 2.0), rng.uniform(10, 100), rng.uniform(5, 50)
        K, L, T, G = (np.array(v) for v in fn(q, dq, Md, Kd, Cd))
        q_m, r_m = rng.normal(0, 30.0), rng.normal(0, 3e3)
        state_form = K @ np.array([q[0], dq[0]]) + T[0, 0] * r_m
        deviation = K @ np.array([q[0] - q_m, dq[0]]) + T[0, 0] * (r_m - Kd * q_m)
        worst = max(worst, float(np.abs(state_form - deviation)[0] / (1 + np.abs(state_form)[0])))
        wrong = -K @ np.array([q[0] - q_m, dq[0]]) + T[0, 0] * (r_m - Kd * q_m)
        flipped = min(flipped, float(np.abs(state_form - wrong)[0]))
    assert worst < 1e-12 and flipped > 1e-3, (worst, flipped)


def _unlimited(b):
    """The build with its actuators unlimited (the laws without anti-windup; the rail, which
    the supervisor guards, kept)."""
    return dataclasses.replace(b, design=dataclasses.replace(
        b.design, limits=Limits(position=b.design.limits.position)))


def test_weight_laws_are_still_at_zero_error(cart):
    """e = 0 and φ̃ = 0 (and no leak): every weight keeps its value exactly."""
    cfg = dataclasses.replace(cart.design.controller, sigma=0.0, sigma_v=0.0)
    unlimited = _unlimited(cart)
    c = design_controller(unlimited.design, unlimited.mechanics, unlimited.reference, cfg)
    rng = np.random.default_rng(8)
    start = c.block("W_K").offset
    for _ in range(20):
        xc = _random_controller_state(c, rng)
        x = rng.normal(0, [1.0, 0.15, 1.0, 0.5])
        xc[c.block("q_m").offset], xc[c.block("dq_m").offset] = x[0], x[2]  # e = 0
        xc[c.block("q_bm").offset], xc[c.block("dq_bm").offset] = x[1], x[3]  # φ̃ = 0
        xc_next = np.array(c.step(xc, x, rng.uniform(0, 20))[0]).ravel()
        assert np.array_equal(xc_next[start:], xc[start:])
        # and a non-zero error moves every gain block
        x2 = x + np.array([0.05, 0.02, 0.1, 0.05])
        moved = np.array(c.step(xc, x2, 1.0)[0]).ravel()
        for name in ("W_K", "W_L", "W_T", "W_G", "W_v"):
            blk = c.block(name)
            assert np.any(moved[blk.offset:blk.offset + blk.length]
                          != xc[blk.offset:blk.offset + blk.length]), name


def test_effort_is_clipped_and_the_laws_hold_while_saturated(cart):
    """|τ| never exceeds the design's limit; where the unclipped command would, every weight
    keeps its value (anti-windup) while the reference models advance as without a limit; below
    the limit the step equals the unlimited controller's exactly."""
    limit = cart.design.limits.effort[0]
    assert limit == 20.0
    # the unlimited controller keeps the generator's acceleration bound of the limited one
    bound = tuple(cart.controller.a_max)
    c = cart.controller
    unlimited = _unlimited(cart)
    free = design_controller(unlimited.design, unlimited.mechanics, unlimited.reference,
                             dataclasses.replace(cart.design.controller, accel_limit=bound))
    rng = np.random.default_rng(12)
    start = c.block("W_K").offset
    counts = {"saturated": 0, "free": 0}
    plan = cart.plan
    for k in range(300):
        xc = _random_controller_state(c, rng)
        t = float(rng.uniform(0, 20))
        i = int(round(t / cart.design.reference.step))
        x = np.array([plan.q_ad[i, 0], plan.q_b[i], plan.dq_ad[i, 0], plan.dq_b[i]])
        xc[:6] = [x[0], x[2], x[0], x[2], x[1], x[3]]  # models and generator on the plan
        x = x + rng.normal(0, [1.0, 0.15, 1.0, 0.5]) * (1.0 if k % 2 else 0.01)
        xc_next, tau = (np.array(v).ravel() for v in c.step(xc, x, t))
        xc_free, tau_free = (np.array(v).ravel() for v in free.step(xc, x, t))
        assert abs(tau[0]) <= limit
        np.testing.assert_array_equal(xc_next[:start], xc_free[:start])
        if abs(tau_free[0]) > limit:
            counts["saturated"] += 1
            assert tau[0] == np.sign(tau_free[0]) * limit
            np.testing.assert_array_equal(xc_next[start:], xc[start:])
        else:
            counts["free"] += 1
            assert tau[0] == tau_free[0]
            np.testing.assert_array_equal(xc_next, xc_free)
    assert min(counts.values()) >= 30, counts  # both branches were exercised


def test_paper_configuration_runs_the_printed_laws(builds):
    """cart_pendulum_paper: zero initial weights, and one period of its weights equals explicit
    Euler on (36) as printed (no σ term; W_G without q̄_b, docs/method.md) and (50) with its σ term, in
    numpy from the monitor's e, r_m and φ̃ (no projection acts: ‖Ŵ‖ stays far inside R)."""
    b = builds["cart_pendulum_paper"]
    c, cfg = b.controller, b.controller.config
    assert cfg.init == "zero" and cfg.sigma == 0.0 and cfg.sigma_v == 1e-6 and not c.fits
    start = c.block("W_K").offset
    assert not np.any(c.xc0[start:])
    names = c.signal_names
    target = b.design.reference.target.function()
    rng = np.random.default_rng(31)
    plan, checked = b.plan, 0
    for _ in range(80):
        xc = c.xc0.copy()
        t = float(rng.uniform(1, 19))
        i = int(round(t / b.design.reference.step))
        x = np.array([plan.q_ad[i, 0], plan.q_b[i], plan.dq_ad[i, 0], plan.dq_b[i]])
        xc[:6] = np.array([x[0], x[2], x[0], x[2], x[1], x[3]]) + rng.normal(0, 0.01, 6)
        xc[start:] = rng.normal(0, 0.01, xc.size - start)
        x = x + rng.normal(0, [0.02, 0.01, 0.02, 0.02])
        xc_next, tau = (np.array(v).ravel() for v in c.step(xc, x, t))
        if abs(tau[0]) >= b.design.limits.effort[0]:
            continue  # saturated: the laws hold (tested above)
        sig = dict(zip(names, np.array(c.monitor(xc, x, t)).ravel()))
        e = np.array([sig["e[0]"], sig["e[1]"]])
        rho, bP = e @ c.P_m @ e, (c.P_m @ e)[1]  # eᵀP_m e, eᵀ P_m (B)_1
        qbar_a, qbar_b = x[[0, 2]], x[[1, 3]]
        state = dict(q_cart=x[0], q_pole=x[1], dq_cart=x[2], dq_pole=x[3])
        S = c.basis.expression(np.array([[state[k]] for k in c.basis.inputs]))[:, 0]
        q_bd, dq_bd, ddq_bd = (float(v) for v in target(t))
        q_bd = sig["q_bd"]  # with the outer loop's lean (tested on its own above)
        blk = {k.name: xc[k.offset:k.offset + k.length] for k in c.layout}
        z = dict(q_bd=q_bd, dq_bd=dq_bd, ddq_bd=ddq_bd, q_pole=x[1], dq_pole=x[3],
                 q_ad_cart=blk["q_ad"][0], dq_ad_cart=blk["dq_ad"][0])
        S_v = c.basis_v.expression(np.array([[z[k]] for k in c.basis_v.inputs]))[:, 0]
        g = cfg.gamma
        laws = {"W_K": np.concatenate([-g["K"] * S * qbar_a[j] * rho * bP for j in range(2)]),
                "W_L": np.concatenate([-g["L"] * S * qbar_b[j] * rho * bP for j in range(2)]),
                "W_T": -g["T"] * S * sig["r_m"] * rho * bP,
                "W_G": -g["G"] * S * rho * bP,  # (36) corrected (docs/method.md): no q̄_b
                "W_v": g["v"] * S_v * (np.array([sig["phi_tilde[0]"], sig["phi_tilde[1]"]])
                                       @ c.P_W[:, 1]) - cfg.sigma_v * g["v"] * blk["W_v"]}  # (50)
        for name, law in laws.items():
            expected = blk[name] + cfg.dt * law
            got = xc_next[c.block(name).offset:][:c.block(name).length]
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(
                expected).max(), err_msg=name)
        checked += 1
    assert checked >= 40, checked


@pytest.mark.parametrize("limits, field", [
    (dict(effort=[-1.0]), "limits.effort"), (dict(effort=[0.0]), "limits.effort"),
    (dict(effort=[1.0, 2.0]), "limits.effort"), (dict(effort=[float("inf")]), "limits.effort"),
    (dict(effort="20"), "limits.effort"), (dict(force=[1.0]), "limits")])
def test_bad_limits_are_rejected_by_name(cart, limits, field):
    with pytest.raises(ValidationError) as info:
        make_design("x", cart.design.robot, limits=limits)
    assert info.value.field == field


def test_leak_pulls_toward_the_initial_weights(cart):
    c = cart.controller
    xc = c.xc0.copy()
    xc[c.block("W_G").offset] += 1.0  # away from Ŵ_0, with e = φ̃ = 0 at the plan's start
    x = np.concatenate([cart.plan.q0, cart.plan.dq0])
    moved = np.array(c.step(xc, x, 0.0)[0]).ravel()[c.block("W_G").offset]
    cfg = c.config
    assert moved == pytest.approx(c.xc0[c.block("W_G").offset] + 1.0
                                  - cfg.dt * cfg.sigma * cfg.gamma["G"], rel=1e-12)


def test_projection_bounds_every_weight_block(cart):
    """Whatever the measurement, no block leaves the ball ‖Ŵ - Ŵ_0‖ <= R after a period."""
    c = cart.controller
    cfg = c.config
    rng = np.random.default_rng(9)
    xc = c.xc0.copy()
    for name in ("W_K", "W_L", "W_T", "W_G", "W_v"):
        blk = c.block(name)
        xc[blk.offset:blk.offset + blk.length] += rng.normal(0, 50.0, blk.length)  # far outside
    x = np.array([0.8, 0.4, -4.0, 3.0])  # a large matching error: the laws push hard
    xc_next = np.array(c.step(xc, x, 3.0)[0]).ravel()
    for name in ("W_K", "W_L", "W_T", "W_G", "W_v"):
        blk = c.block(name)
        W0 = c.xc0[blk.offset:blk.offset + blk.length]
        R = cfg.radius * max(np.linalg.norm(W0), cfg.radius_floor)
        assert np.linalg.norm(xc_next[blk.offset:blk.offset + blk.length] - W0) \
            == pytest.approx(R, rel=1e-12), name


def test_lyapunov_solutions_of_35_and_51(cart):
    c = cart.controller
    # P_m and P_W are stored to 10 significant digits (ledger.quantized): residual ~1e-10 ‖P‖‖A‖
    residual = c.P_m @ c.A_m + c.A_m.T @ c.P_m + c.config.Q_m  # (35)
    assert np.max(np.abs(residual)) < 1e-9 * np.linalg.norm(c.P_m, 2) * np.linalg.norm(c.A_m, 2)
    assert np.all(np.linalg.eigvalsh(c.P_m) > 0)
    target = cart.design.reference.target
    A_W = np.array([[0, 1], [-target.k1, -target.k2]])
    assert np.max(np.abs(c.P_W @ A_W + A_W.T @ c.P_W + c.config.Q_W)) \
        < 1e-9 * np.linalg.norm(c.P_W, 2) * np.linalg.norm(A_W, 2)
    # the steady-state reference model is that of the CARE gains (22)
    assert c.A_m[1, 0] == pytest.approx(-cart.lqr.K_d[0, 0, 0], rel=1e-6)


def test_xc_layout_matches_manifest_and_init(cart):
    manifest = json.loads((ROOT / "generated" / "cart_pendulum" / "manifest.json").read_text())
    entry = manifest["controller"]
    c = cart.controller
    assert entry["xc_layout"] == [blk.as_dict() for blk in c.layout]
    offset = 0
    for blk in entry["xc_layout"]:
        assert blk["offset"] == offset
        offset += blk["length"]
    assert offset == entry["nxc"] == c.nxc
    assert manifest["functions"]["cart_pendulum_controller_init"]["outputs"][0]["shape"] == [c.nxc, 1]
    assert np.array_equal(np.array(c.init()["xc"]).ravel(), c.xc0)
    l, l_v = c.basis.size, c.basis_v.size
    assert {b["name"]: b["length"] for b in entry["xc_layout"]} == {
        "q_m": 1, "dq_m": 1, "q_ad": 1, "dq_ad": 1, "q_bm": 1, "dq_bm": 1,
        "W_K": 2 * l, "W_L": 2 * l, "W_T": l, "W_G": l, "W_v": l_v}
    assert entry["dt"] == c.config.dt and entry["noise"]["gains"] == list(c.config.noise)


def test_fit_of_initial_weights_is_accurate(cart):
    c = cart.controller
    assert c.fits["gains"].relative() < 1e-2  # measured 1.0e-3
    assert c.fits["v"].relative() < 1e-2  # measured 9.4e-4
    assert c.basis.inputs == ("q_pole", "dq_pole")  # the cart-pendulum is invariant in x
    assert set(c.basis_v.inputs) == {"q_bd", "dq_bd", "ddq_bd", "q_pole", "dq_pole"}


def test_initial_weights_do_not_depend_on_the_last_bits(cart, monkeypatch):
    """The fitted weights go into the generated C: a 1-ulp change of every fit target (as another
    BLAS or libm would make) must give the same xc0, bit for bit."""
    fit = controller_module.fit_weights

    def nudged(basis, z, targets, *args, **kwargs):
        return fit(basis, z, np.nextafter(targets, np.inf), *args, **kwargs)

    monkeypatch.setattr(controller_module, "fit_weights", nudged)
    again = design_controller(cart.design, cart.mechanics, cart.reference, cart.design.controller)
    assert np.array_equal(again.xc0, cart.controller.xc0)


def test_zero_initial_weights_are_available(cart):
    c = design_controller(cart.design, cart.mechanics, cart.reference,
                          dataclasses.replace(cart.design.controller, init="zero"))
    assert np.all(c.xc0[c.block("W_K").offset:] == 0.0)


@pytest.mark.parametrize("options, field", [
    (dict(dt=0.05), "controller.dt"),  # too coarse for the reference model / robot
    (dict(dt=0.001, gamma=dict(K=1e9)), "controller.dt"),  # leak σΓ too stiff for dt
    (dict(dt=-1.0), "controller.dt"),
    (dict(dt=0.001, noise=[0.1, -0.1]), "controller.noise"),
    (dict(dt=0.001, noise=[0.1]), "controller.noise"),
    (dict(dt=0.001, init="random"), "controller.init"),
    (dict(dt=0.001, robust="tanh"), "controller.robust"),
    (dict(dt=0.001, regressors="plan"), "controller.regressors"),
    (dict(dt=0.001, law="composite"), "controller.law"),
    (dict(dt=0.001, Q_m=[[1, 0], [0, -1]]), "controller.Q_m"),
    (dict(dt=0.001, gamma=dict(Z=1.0)), "controller.gamma"),
    (dict(dt=0.001, boundary=0.0), "controller.boundary"),
    (dict(dt=0.001, inputs=["q_nothing"]), "controller.inputs"),
    (dict(dt=0.001, frobnicate=1), "controller"),
    (dict(), "controller.dt"),
])
def test_bad_controller_options_are_rejected_by_name(cart, options, field):
    d = cart.design
    ref = d.reference
    with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
        design = make_design("bad", d.robot, lqr=dict(Q=ref.weights.Q, M_d=ref.weights.M_d,
                                                      t0=0.0, tf=12.0, step=0.01),
                             plan=dict(q_bd=ref.target.text, k1=ref.target.k1, k2=ref.target.k2,
                                       dq0=[None, 0.0]),
                             controller=options)
        build(design)


def test_bad_controller_in_a_design_script_writes_nothing(tmp_path, capsys):
    script = tmp_path / "bad.py"
    script.write_text(
        "import runpy\n"
        f"base = runpy.run_path({str(ROOT / 'designs' / 'cart_pendulum.py')!r})\n"
        "from pjnn_sym import make_design\n"
        "def design():\n"
        "    return make_design('bad', base['cart_pendulum_robot'](), lqr=base['LQR'],\n"
        "                       plan=dict(q_bd='pi/30*sin(t)', k1=64.0, k2=16.0,\n"
        "                                 dq0=[None, 0.0]),\n"
        "                       controller=dict(base['CONTROLLER'], dt=0.02))\n")
    out = tmp_path / "out"
    assert main(["generate", str(script), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("pjnn-sym: error: controller.dt: 0.02 s is too coarse") and \
        "Traceback" not in error
    assert not out.exists()


def test_controller_needs_the_reference_design(cart):
    with pytest.raises(ValidationError, match="controller"):
        make_design("bad", cart.design.robot, controller=dict(dt=0.001))
    with pytest.raises(ValidationError, match="controller.dt"):
        make_controller_config(2, {"noise": [0, 0]})


def test_two_actuated_joints_with_negative_coupling():
    """n - 1 = 2: a gantry (x, y prismatic) carrying a pole whose passive axis is diagonal, so
    both carriages couple to it, with a negative sign (M_b⁻¹ M_ba < 0 flips (50), docs/method.md
    (50)-(52)). The layout has the n-1 = 2 block sizes, the minimum-norm generator drives both
    carriages, and the HONN closed loop tracks on the nominal plant (measured 1.1e-3 rad RMS
    over [3, 8] s, noise-free)."""
    half = np.sqrt(0.5)
    robot = Robot("gantry", (
        Link("x", "prismatic", axis=(1, 0, 0), mass=2.0),
        Link("y", "prismatic", axis=(0, 1, 0), mass=1.5),
        Link("pole", "revolute", axis=(half, -half, 0), mass=0.3, com=(0, 0, 0.2),
             inertia=rod_inertia(0.3, 0.4, along="z"), actuated=False)), gravity=(0, 0, -9.81))
    design = make_design(
        "gantry", robot, lqr=dict(Q=np.diag([1000.0, 1000.0]), M_d=np.eye(2), t0=0.0, tf=10.0,
                                  step=0.005),
        plan=dict(q_bd="0.05*sin(t)", k1=25.0, k2=10.0, dq0=[None, None, 0.0]),
        controller=dict(dt=0.001, noise=[0, 0, 0], order=3, order_v=2, sigma=1e-5, sigma_v=1e-3,
                        gamma=dict(K=1e6, L=1e6, T=1e6, G=1e6, v=1e4), k2=3000.0))
    b = build(design)
    c = b.controller
    l, l_v = c.basis.size, c.basis_v.size
    assert {blk.name: blk.length for blk in c.layout} == {
        "q_m": 2, "dq_m": 2, "q_ad": 2, "dq_ad": 2, "q_bm": 1, "dq_bm": 1,
        "W_K": 2 * 4 * l, "W_L": 2 * 2 * l, "W_T": 2 * 2 * l, "W_G": 2 * l, "W_v": 2 * l_v}
    assert np.array_equal(c.coupling_sign, [-1.0, -1.0])
    assert c.fits["gains"].relative() < 5e-2 and c.fits["v"].relative() < 5e-2  # 3.0e-2, 2.2e-2
    study = run_study(b, Scenario(seeds=1, starts=(0.0,), t_end=8.0, window=(3.0, 8.0),
                                  controllers=("honn",)), progress=False)
    s = study.metrics["honn"].summary()
    assert s["fell"] == 0 and s["rms_mean"] < 3e-3, s
    v_hat = study.paths["honn"].signal("v_hat")
    assert np.all(np.max(np.abs(v_hat), axis=(0, 1)) > 0.1)  # both carriages are driven
    # the stored weights are read back in the right orientation: K̂ (2x4) and T̂ (2x2) from xc0
    # equal the ideal gains they were fitted to (a transposed or column-major read would not)
    from pjnn_sym.honn import blockwise
    import casadi as ca
    ideal = b.gains.function()
    Kd, Cd = b.lqr.P_inf[2:, :2], b.lqr.P_inf[2:, 2:]
    for q_pole in (-0.08, 0.0, 0.06):
        x = np.array([0.3, -0.2, q_pole, 0.1, -0.1, 0.2])
        K, _, T, _ = (np.array(v) for v in ideal(x[:3], x[3:], np.eye(2), Kd, Cd))
        S = c.basis.evaluate(np.array([[x[2], x[5]]]))[0]
        for name, rows_, cols, expected in (("W_K", 2, 4, K), ("W_T", 2, 2, T)):
            blk = c.block(name)
            got = np.array(ca.DM(blockwise(ca.DM(c.xc0[blk.offset:blk.offset + blk.length]),
                                           ca.DM(S), rows_, cols)))
            assert np.max(np.abs(got - expected)) < 5e-2 * np.max(np.abs(expected)), name
