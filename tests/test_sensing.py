"""The sensing model of the study: what a wrapped controller sees equals encoder quantisation,
backward differences, the exact first-order low-pass and a pure delay, computed here in numpy
from a recorded measurement; bad options are rejected by name."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from pjnn_sym import ValidationError
from pjnn_sym.sensing import make_sensing, sensed

DT = 0.001


def _echo():
    """A 'controller' whose output is the measurement it was given (and a counter state)."""
    xc, x, t = ca.MX.sym("xc", 1), ca.MX.sym("x", 4), ca.MX.sym("t")
    return ca.Function("echo", [xc, x, t], [xc + 1, x], ["xc", "x", "t"], ["xc_next", "tau_a"])


def _run(options, xs):
    step, xc0, _ = sensed(make_sensing(2, options), _echo(), np.zeros(1), DT)
    xc, seen = xc0, []
    for k, x in enumerate(xs):
        xc, y = (np.array(v).ravel() for v in step(xc, x, k * DT))
        seen.append(y)
    return np.array(seen)


def _trajectory(steps=400, seed=2):
    rng = np.random.default_rng(seed)
    t = DT * np.arange(steps)
    q = np.column_stack([0.3 * np.sin(3 * t) + 0.01 * rng.normal(size=steps).cumsum() * 0.01,
                         0.05 + 0.1 * np.cos(7 * t)])
    dq = np.column_stack([0.9 * np.cos(3 * t), -0.7 * np.sin(7 * t)])
    return np.hstack([q, dq])


def test_exact_sensing_is_the_controller_itself():
    step = _echo()
    wrapped, xc0, _ = sensed(make_sensing(2, None), step, np.zeros(1), DT)
    assert wrapped is step and xc0.size == 1


def test_encoders_and_backward_difference():
    xs = _trajectory()
    res = np.array([1e-4, 2 * math.pi / 4096])
    seen = _run(dict(resolution=res.tolist(), velocity="difference"), xs)
    q_hat = res * np.floor(xs[:, :2] / res + 0.5)
    np.testing.assert_allclose(seen[:, :2], q_hat, rtol=0, atol=1e-15)
    assert np.all(np.abs(seen[:, :2] - xs[:, :2]) <= res / 2 + 1e-15)
    diff = np.vstack([np.zeros(2), np.diff(q_hat, axis=0) / DT])  # no spike at the first sample
    np.testing.assert_allclose(seen[:, 2:], diff, rtol=1e-12, atol=1e-9)


def test_low_pass_is_the_exact_first_order_filter():
    xs = _trajectory()
    seen = _run(dict(velocity="filter", cutoff=100.0), xs)
    alpha = 1 - math.exp(-2 * math.pi * 100.0 * DT)
    est, expected = np.zeros(2), []
    for k in range(len(xs)):
        d = np.zeros(2) if k == 0 else (xs[k, :2] - xs[k - 1, :2]) / DT
        est = est + alpha * (d - est)
        expected.append(est)
    np.testing.assert_allclose(seen[:, 2:], np.array(expected), rtol=1e-12, atol=1e-12)
    # the filter lags the true velocity by about 1/(2π f_c) = 1.6 ms once settled
    lag = np.argmax([np.corrcoef(seen[200:, 3], xs[200 - j:len(xs) - j, 3])[0, 1]
                     for j in range(6)])
    assert lag == 2, lag


@pytest.mark.parametrize("delay", [1, 3, 8])
def test_delay_is_a_whole_number_of_periods(delay):
    xs = _trajectory(100)
    seen = _run(dict(delay=delay), xs)
    np.testing.assert_array_equal(seen[delay:], xs[:-delay])
    np.testing.assert_array_equal(seen[:delay], np.repeat(xs[:1], delay, axis=0))


@pytest.mark.parametrize("options, field", [
    (dict(resolution=[-1e-4, 0.0]), "sensing.resolution"),
    (dict(resolution=[1e-4]), "sensing.resolution"),
    (dict(velocity="kalman"), "sensing.velocity"),
    (dict(velocity="filter"), "sensing.cutoff"),
    (dict(velocity="filter", cutoff=-5.0), "sensing.cutoff"),
    (dict(cutoff=50.0), "sensing.cutoff"),
    (dict(delay=-1), "sensing.delay"), (dict(delay=1.5), "sensing.delay"),
    (dict(latency=1), "sensing"),
])
def test_bad_sensing_is_rejected_by_name(options, field):
    with pytest.raises(ValidationError) as info:
        make_sensing(2, options)
    assert info.value.field == field


def test_estimator_cutoff_rule_and_its_noise(builds):
    """The design step's cut-off: the filter's phase lag at the fastest closed-loop mode is
    PHASE_LAG_DEG (to the 3 digits the cut-off is rounded to); the recorded velocity noise equals
    a Monte Carlo of uniform count errors through the same filter (to 3 %)."""
    from pjnn_sym.estimator import PHASE_LAG_DEG, fastest_closed_loop_mode, velocity_noise

    b = builds["cart_pendulum"]
    est = b.estimator
    mode = fastest_closed_loop_mode(b.controller, b.design.reference.target)
    lag = math.degrees(math.atan(mode / (2 * math.pi * est.sensing.cutoff)))
    assert abs(lag - PHASE_LAG_DEG) < 0.01, lag
    dt, res, cutoff = b.controller.config.dt, est.sensing.resolution[1], est.sensing.cutoff
    rng = np.random.default_rng(4)
    error = rng.uniform(-res / 2, res / 2, 200000)
    alpha = 1 - math.exp(-2 * math.pi * cutoff * dt)
    difference = np.diff(error) / dt
    out = np.empty_like(difference)
    y = 0.0
    for k, d in enumerate(difference):
        y += alpha * (d - y)
        out[k] = y
    measured = float(np.std(out[1000:]))
    assert abs(measured / velocity_noise(res, cutoff, dt) - 1) < 0.03, measured
    assert est.velocity_noise[1] == velocity_noise(res, cutoff, dt)


def test_the_study_feeds_what_the_sensing_gives(builds):
    """The study's controllers see the encoders: the same paths give a different pole RMS with
    the design's encoders and filter than with the exact state, and still stand."""
    from pjnn_sym.study import Scenario, run_study

    b = builds["cart_pendulum"]
    results = {}
    for label, sensing in (("exact", None), ("encoders", b.estimator.sensing)):
        scenario = Scenario(seeds=1, starts=(0.05,), t_end=4.0, window=(1.0, 4.0),
                            controllers=("honn",), sensing=sensing)
        results[label] = run_study(b, scenario, progress=False).metrics["honn"].summary()
    assert results["exact"]["fell"] == results["encoders"]["fell"] == 0
    assert abs(results["encoders"]["rms_mean"] / results["exact"]["rms_mean"] - 1) > 1e-3


@pytest.mark.parametrize("sensing, field", [
    (dict(), "sensing.resolution"), (dict(resolution=[1e-4, 0.0]), "sensing.resolution"),
    (dict(resolution=[1e-4]), "sensing.resolution"), (dict(resolution=[1e3, 1e-3]),
                                                       "sensing.resolution"),
    (dict(resolution=[1e-4, 1e-3], cutoff=600.0), "sensing.cutoff"),  # Nyquist at dt = 1 ms
    (dict(resolution=[1e-4, 1e-3], cutoff=-1.0), "sensing.cutoff"),
    (dict(resolution=[1e-4, 1e-3], delay=1), "sensing"),
])
def test_bad_design_sensing_is_rejected_by_name(builds, sensing, field):
    from pjnn_sym import make_design

    d = builds["cart_pendulum"].design
    ref = d.reference
    with pytest.raises(ValidationError) as info:
        make_design("bad", d.robot, lqr=dict(Q=ref.weights.Q, M_d=ref.weights.M_d, t0=0.0,
                                             tf=8.0, step=0.01),
                    plan=dict(q_bd=ref.target.text, k1=ref.target.k1, k2=ref.target.k2),
                    controller=dict(dt=0.001), sensing=sensing)
    assert info.value.field == field


def test_sensing_needs_a_controller(builds):
    from pjnn_sym import make_design

    with pytest.raises(ValidationError) as info:
        make_design("bad", builds["cart_pendulum"].design.robot,
                    sensing=dict(resolution=[1e-4, 1e-3]))
    assert info.value.field == "sensing"


@pytest.mark.parametrize("bad", [dict(q_a=1.0), dict(q_a=1.0, q_b=1.0, dq=1.0, effort=-1.0),
                                 dict(q_a=1.0, q_b=1.0, dq=1.0, effort=1.0, speed=2.0)])
def test_bad_lqr_peer_weights_are_rejected(bad):
    from pjnn_sym.study import Scenario

    with pytest.raises(ValidationError, match="lqr_weights"):
        Scenario(lqr_weights=bad)


def test_lqr_peer_weights_reach_the_peer(builds):
    from pjnn_sym.study import LQR_PEER_WEIGHTS, Scenario, run_study

    b = builds["cart_pendulum"]
    rates = []
    for effort in (0.01, 1.0):
        scenario = Scenario(seeds=1, starts=(0.05,), t_end=3.0, window=(1.0, 3.0),
                            controllers=("lqr",), lqr_weights=dict(LQR_PEER_WEIGHTS,
                                                                   effort=effort))
        rates.append(run_study(b, scenario, progress=False).metrics["lqr"].summary()["force_rate"])
    assert rates[1] < 0.5 * rates[0], rates  # a costlier effort: a gentler force


def test_a_sensing_for_another_robot_is_refused():
    step = _echo()
    with pytest.raises(ValidationError, match="sensing.resolution"):
        sensed(make_sensing(3, dict(delay=1)), step, np.zeros(1), DT)
    with pytest.raises(ValidationError, match="sensing"):
        sensed("encoders", step, np.zeros(1), DT)
