"""Stage 'plan': the passive target, the ideal v* of (46), and the nominal plan; design options."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS
from pjnn_sym import ModelError, ValidationError, make_design
from pjnn_sym.plan import (drift_free_velocity, ideal_generator, make_target, nominal_plan,
                           parse_expression)
from pjnn_sym.sampling import sample_states


def test_shipped_plan_follows_the_passive_target(builds):
    """Noise-free nominal model under v*: RMS(q_b - q_bd) over [5, 22] s <= 1e-6 rad."""
    plan = builds["cart_pendulum"].plan
    after = plan.t >= 5.0
    rms = np.sqrt(np.mean((plan.q_b[after] - plan.q_bd[after]) ** 2))
    assert rms <= 1e-6, rms
    assert plan.t[-1] >= 22.0
    assert np.allclose(plan.q_bd, np.pi / 30 * np.sin(plan.t), atol=1e-15)


@pytest.mark.parametrize("name", DESIGNS)
def test_v_star_makes_the_passive_joint_follow_45(builds, name):
    """τ_a realising q̈_a = v* through (9), then (5): q̈_b equals f_m of (45)."""
    b = builds[name]
    part, dyn = b.partition, b.dynamics
    generator = ideal_generator(part, make_target("0.1*sin(2*t)", 9.0, 6.0))
    fv = generator.function()
    n_a = part.n_a
    qs, dqs = sample_states(dyn.robot, 30, seed=13)
    qs[:, -1] *= 0.3  # keep the passive joint where it is coupled
    for q, dq in zip(qs, dqs):
        t = float(np.random.default_rng(int(abs(q[0]) * 1e6)).uniform(0, 10))
        v_star, f_m = (np.array(x).ravel() for x in fv(q, dq, t))
        values = part.evaluate(q, dq)
        tau = values["calM"] @ v_star + values["calC_a"] @ dq[:n_a] \
            + values["calC_b"].ravel() * dq[n_a] + values["calG"].ravel()  # (9)
        ddq = np.array(dyn.function("ddq")(q, dq, tau)).ravel()
        assert np.allclose(ddq[:n_a], v_star, rtol=1e-9, atol=1e-9)
        assert abs(ddq[n_a] - f_m[0]) <= 1e-9 * (1 + abs(f_m[0]))


def test_target_derivatives_are_exact():
    target = make_target("pi/30*sin(t) + 0.1*t**2", 1.0, 2.0)
    fn = target.function()
    for t in (0.0, 0.3, 7.1):
        q, dq, ddq = (float(v) for v in fn(t))
        assert q == pytest.approx(np.pi / 30 * np.sin(t) + 0.1 * t * t, abs=1e-15)
        assert dq == pytest.approx(np.pi / 30 * np.cos(t) + 0.2 * t, abs=1e-15)
        assert ddq == pytest.approx(-np.pi / 30 * np.sin(t) + 0.2, abs=1e-15)


@pytest.mark.parametrize("text, message", [
    ("__import__('os')", r"plan\.q_bd: .* uses"),
    ("sin(t", r"not a valid expression"),
    ("x + t", r"uses 'x'"),
    (3.0, r"is not a string"),
])
def test_bad_target_text_is_rejected(text, message):
    with pytest.raises(ValidationError, match=message):
        parse_expression(text)


def test_bad_gains_are_rejected():
    with pytest.raises(ValidationError, match=r"plan\.k1: -1\.0 1/s² is not positive"):
        make_target("sin(t)", -1.0, 1.0)
    with pytest.raises(ValidationError, match=r"plan\.k2: 0\.0 1/s is not positive"):
        make_target("sin(t)", 1.0, 0.0)


def test_plan_where_the_coupling_changes_sign_is_rejected(builds):
    """A pole swinging past horizontal (cos θ = 0: M_ba = m l cos θ vanishes) is refused."""
    part = builds["cart_pendulum"].partition
    generator = ideal_generator(part, make_target("2*sin(t)", 4.0, 4.0))
    with pytest.raises(ModelError, match=r"coupling M_b⁻¹ M_ba of passive joint 'pole'"):
        nominal_plan(generator, np.zeros(2), np.zeros(2), np.linspace(0.0, 4.0, 401))


def test_lqr_tables_are_those_of_the_plan(builds):
    b = builds["cart_pendulum"]
    assert np.allclose(b.lqr.qbar_d, b.plan.qbar_d(), rtol=1e-13, atol=1e-13)
    assert b.lqr.t[-1] - b.lqr.t[0] >= 22.0
    # the gains fade to zero at tf (P(tf) = Qf = 0) and are at the CARE values at t0
    assert np.all(b.lqr.K_d[-1] == 0.0)
    assert b.lqr.K_d[0, 0, 0] == pytest.approx(b.lqr.P_inf[1, 0], rel=1e-9)


@pytest.mark.parametrize("kwargs, message", [
    (dict(lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.1)), r"plan: is missing"),
    (dict(lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.1, foo=1),
          plan=dict(q_bd="sin(t)", k1=1, k2=1)), r"lqr: unknown option\(s\) 'foo'"),
    (dict(lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.3),
          plan=dict(q_bd="sin(t)", k1=1, k2=1)), r"lqr\.step: 0\.3 s does not divide"),
    (dict(lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.1),
          plan=dict(q_bd="sin(t)", k1=1)), r"plan\.k2: is missing"),
    (dict(lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.1),
          plan=dict(q_bd="sin(t)", k1=1, k2=1, q0=[0.0])), r"plan\.q0: has shape \(1,\)"),
    (dict(lqr=dict(Q=np.eye(2), M_d=[[1.0]], t0=0, tf=1, step=0.1),
          plan=dict(q_bd="sin(t)", k1=1, k2=1)), r"lqr\.Q: has shape \(2, 2\); expected shape \(1, 1\)"),
])
def test_design_options_are_validated(designs, kwargs, message):
    robot = designs["cart_pendulum"].robot
    with pytest.raises(ValidationError, match=message):
        make_design("x", robot, **kwargs)


def test_posture_still_solves_46_and_moves_only_the_null_space(builds):
    """With a posture, ``M_ba v* = r`` still holds (so (44) gives ``f_m``), and ``v* - v_0`` lies
    along ``M_baᵀ``: the posture acts only where the passive joint does not feel it."""
    from pjnn_sym.plan import make_posture, v_star_expression

    b = builds["rail_arm"]
    part, dyn = b.partition, b.dynamics
    posture = b.design.reference.target.posture
    assert posture == make_posture(dict(home=[None, 0.6, -0.6], kp=100.0, kd=20.0), 3)
    plain = make_target("0.1*sin(2*t)", 9.0, 6.0)
    held = make_target("0.1*sin(2*t)", 9.0, 6.0, posture)
    n_a = part.n_a
    fns = {}
    for label, target in (("plain", plain), ("held", held)):
        v, f_m = v_star_expression(part, target, target.q_bd, target.dq_bd, target.ddq_bd)
        fns[label] = ca.Function(label, [dyn.q, dyn.dq, target.t], [v, f_m])
    coupling = ca.Function("M_ba", [dyn.q], [part.M_ba])
    qs, dqs = sample_states(dyn.robot, 30, seed=5)
    qs[:, -1] *= 0.3
    for q, dq in zip(qs, dqs):
        v_plain = np.array(fns["plain"](q, dq, 0.7)[0]).ravel()
        v_held = np.array(fns["held"](q, dq, 0.7)[0]).ravel()
        row = np.array(coupling(q)).ravel()
        assert abs(row @ v_held - row @ v_plain) <= 1e-12 * (1 + abs(row @ v_plain))
        v_0 = np.array([0.0] + [-100.0 * (q[i] - h) - 20.0 * dq[i]
                                for i, h in ((1, 0.6), (2, -0.6))])
        along = v_held - v_0
        assert np.linalg.norm(along - row * (row @ along) / (row @ row)) <= 1e-10 * (
            1 + np.linalg.norm(along))
    assert n_a == 3


def test_posture_holds_the_rail_arm_at_home(builds):
    """The shipped rail arm's plan: shoulder and elbow within 0.02 rad of home over 22 s, while
    the pole follows its target (the minimum-norm plan folded the arm, README)."""
    plan = builds["rail_arm"].plan
    assert np.max(np.abs(plan.q_ad[:, 1] - 0.6)) <= 0.02
    assert np.max(np.abs(plan.q_ad[:, 2] + 0.6)) <= 0.02
    after = plan.t >= 5.0
    assert np.sqrt(np.mean((plan.q_b[after] - plan.q_bd[after]) ** 2)) <= 1e-6


@pytest.mark.parametrize("posture, n_a, field", [
    (dict(home=[None, 0.6], kp=1.0, kd=1.0), 1, "plan.posture"),
    (dict(home=[0.1, 0.6, 0.0], kp=1.0, kd=1.0), 3, "plan.posture.home"),
    (dict(home=[None, None, None], kp=1.0, kd=1.0), 3, "plan.posture.home"),
    (dict(home=[None, 0.6], kp=1.0, kd=1.0), 3, "plan.posture.home"),
    (dict(home=[None, 0.6, 0.0], kp=-1.0, kd=1.0), 3, "plan.posture.kp"),
    (dict(home=[None, 0.6, 0.0], kp=1.0), 3, "plan.posture.kd"),
    (dict(home=[None, 0.6, 0.0], kp=1.0, kd=1.0, ki=2.0), 3, "plan.posture"),
    (dict(home=[None, "a", 0.0], kp=1.0, kd=1.0), 3, r"plan.posture.home\[1\]"),
])
def test_bad_posture_is_rejected(posture, n_a, field):
    from pjnn_sym.plan import make_posture

    with pytest.raises(ValidationError, match=rf"^{field}"):
        make_posture(posture, n_a)


def test_drift_free_velocity_cancels_the_carts_mean_velocity(builds):
    """The cart's dynamics do not depend on its position or velocity, so from rest the plan's
    cart velocity is Ẋ(t) and with q̇_a(0) = u it is u + Ẋ(t): the chosen u is -mean(Ẋ)."""
    b = builds["cart_pendulum"]
    generator = ideal_generator(b.partition, make_target("pi/30*sin(t)", 64.0, 16.0))
    t = np.linspace(0.0, 12.0, 1201)
    u = drift_free_velocity(generator, np.zeros(2), (None, 0.0), t)
    rest = nominal_plan(generator, np.zeros(2), np.zeros(2), t)
    nodes = np.unique(np.linspace(0, len(t) - 1, min(len(t), 400)).astype(int))
    assert u[1] == 0.0
    assert u[0] == pytest.approx(-np.mean(rest.dq_ad[nodes, 0]), rel=1e-7)
    chosen = nominal_plan(generator, np.zeros(2), u, t)
    assert np.allclose(chosen.dq_ad[:, 0], rest.dq_ad[:, 0] + u[0], atol=1e-8)
    # from rest the cart travels ~1 m/s x 12 s; drift-free it stays within 1.5 m (over 12 s,
    # not a whole number of periods, the zero mean velocity leaves the swing off-centre)
    assert rest.q_ad[-1, 0] > 10.0
    assert np.max(np.abs(chosen.q_ad[:, 0])) < 1.5


def test_shipped_cart_plan_stays_on_its_rail(builds):
    b = builds["cart_pendulum"]
    assert b.design.reference.dq0 == (None, 0.0)
    assert b.plan.dq0[0] == pytest.approx(-1.0143, abs=1e-3)
    assert abs(np.mean(b.plan.dq_ad)) < 1e-3
    lo, hi = b.design.limits.position[0]
    assert lo <= b.plan.q_ad.min() and b.plan.q_ad.max() <= hi


@pytest.mark.parametrize("dq0, message", [
    ([0.0, None], r"plan\.dq0\[1\]: is None for the passive joint"),
    ([None], r"plan\.dq0: \[None\]; expected 2 initial velocities"),
    (["fast", 0.0], r"plan\.dq0\[0\]: 'fast' is not a real number"),
    ({0: 5.0, 1: 0.0}, r"plan\.dq0: \{0: 5\.0, 1: 0\.0\}; expected 2 initial velocities"),
])
def test_bad_initial_velocity_is_rejected(designs, dq0, message):
    robot = designs["cart_pendulum"].robot
    with pytest.raises(ValidationError, match=message):
        make_design("x", robot, lqr=dict(Q=[[1.0]], M_d=[[1.0]], t0=0, tf=1, step=0.1),
                    plan=dict(q_bd="sin(t)", k1=1, k2=1, dq0=dq0))


def _cart_with(designs, **changes):
    d = designs["cart_pendulum"]
    return make_design("rail", d.robot, lqr=dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=8.0,
                                                  step=0.01),
                       plan=dict(q_bd="pi/30*sin(t)", k1=64.0, k2=16.0,
                                 dq0=changes.pop("dq0", [None, 0.0])), **changes)


@pytest.mark.slow
def test_plan_leaving_the_rail_is_rejected(designs):
    """From rest the cart drifts off a 3 m rail; a 1 m rail is too short for the target (over
    this 8 s horizon the drift-free swing spans -0.85 ... 1.69 m)."""
    from pjnn_sym.pipeline import build
    rail = dict(position=[(-1.5, 1.5), None])
    with pytest.raises(ModelError, match=r"joint 'cart' leaves its limits\.position \[-1\.5, "
                                         r"1\.5\] at t = [0-9.]+ s .* the plan needs \[-0\.0"):
        build(_cart_with(designs, dq0=[0.0, 0.0], limits=rail))
    with pytest.raises(ModelError, match=r"joint 'cart' leaves its limits\.position \[-0\.5, "
                                         r"0\.5\] at t = 0\.5[0-9]* s .* needs \[-0\.8[0-9]*, 1\.6"):
        build(_cart_with(designs, limits=dict(position=[(-0.5, 0.5), None])))
    wide = dict(position=[(-2.0, 2.0), None])
    assert build(_cart_with(designs, limits=wide)).plan.q_ad.max() < 1.7


@pytest.mark.parametrize("position, message", [
    ([(-1.0, 1.0)], r"limits\.position: .* expected 2 entries in joint order \(cart, pole\)"),
    ([(1.0, -1.0), None], r"limits\.position\[0\] \(cart\): \[1\.0, -1\.0\]; expected "
                          r"\(lo, hi\) with lo < hi"),
    ([(0.0, float("nan")), None], r"limits\.position\[0\] \(cart\)"),
])
def test_bad_position_limits_are_rejected(designs, position, message):
    with pytest.raises(ValidationError, match=message):
        _cart_with(designs, limits=dict(position=position))


def test_buffered_evaluation_is_the_ordinary_call_bit_for_bit(builds):
    """The plan's right-hand side is evaluated through ``Function.buffer`` (evaluate.py): on
    the cart's generator (two outputs) and coupling and the three-link arm's 3x3 mass matrix,
    at 200 seeded states, every output equals the ordinary call exactly (column-major
    entries); a sparse output falls back to the ordinary call; a failing evaluation raises
    as the ordinary call does, never returning the previous outputs."""
    import casadi as ca

    from pjnn_sym.evaluate import buffered

    cart, arm = builds["cart_pendulum"], builds["three_link_arm"]
    fv = cart.generator.function()
    d = cart.dynamics
    coupling = ca.Function("coupling", [d.q], [cart.partition.M_ba / cart.partition.M_b])
    mass = arm.dynamics.function("M")
    assert mass.sparsity_out(0).is_dense() and mass.size_out(0) == (3, 3)
    fast_v, fast_c, fast_m = buffered(fv), buffered(coupling), buffered(mass)
    rng = np.random.default_rng(3)
    for _ in range(200):
        q, dq, t = rng.normal(size=2), rng.normal(size=2), rng.uniform(0, 20)
        q3 = rng.normal(size=3)
        for fast, slow in ((fast_v(q, dq, t), fv.call([q, dq, t])),
                           (fast_c(q), coupling.call([q])), (fast_m(q3), mass.call([q3]))):
            assert len(fast) == len(slow)
            for a, b in zip(fast, slow):
                assert np.array_equal(a, np.array(b).ravel(order="F"))
    assert len(fast_v(q, dq, t)) == fv.n_out() == 2
    x = ca.SX.sym("x", 2)
    sparse = ca.Function("sparse", [x], [ca.diag(x)])
    np.testing.assert_array_equal(buffered(sparse)(np.array([2.0, 3.0]))[0], [2.0, 0, 0, 3.0])
    y = ca.MX.sym("y")
    checked = buffered(ca.Function("checked", [y], [2 * y.attachAssert(y > 0, "y > 0")]))
    np.testing.assert_array_equal(checked(1.5)[0], [3.0])
    with pytest.raises(RuntimeError, match="y > 0"):
        checked(-1.0)
    with pytest.raises(TypeError, match="takes 1 arguments, got 2"):
        checked(1.0, 2.0)
