"""Continuous operation: the controller keeps controlling for as long as it is called.

Past the switch time the reference table continues on its periodic steady state
(pjnn_sym.continuation); the typed C API reads it at an integer phase of the tick, so that time
stays exact in the float build. Shown here on the compiled cart-pendulum over 300 s and one hour,
double and float, from the full state and from the encoders, and on the continuation's own
defining equations."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from pjnn_sym import ValidationError, codegen, make_design
from pjnn_sym.continuation import (continue_reference, periodic_costate_check, target_period,
                                   _trig_periods)
from pjnn_sym.plan import make_target, rig_start
from pjnn_sym.numpy_reference import reference_step

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
NAME = "cart_pendulum"


@pytest.fixture(scope="module")
def cart(builds):
    return builds[NAME]


@pytest.fixture(scope="module")
def programs(cart, tmp_path_factory):
    """The long-run harness (tests/data/long_run.c) compiled against a fresh cart-pendulum
    folder, in double and in float, with the strict flags."""
    folder = codegen.write(codegen.generate(cart), tmp_path_factory.mktemp("long") / NAME)
    x0 = rig_start(cart.plan, cart.design.reference.dq0)  # the rig at rest at the plan's start
    source = (ROOT / "tests" / "data" / "long_run.c").read_text()
    for key, value in (("@NAME@", NAME), ("@MACRO@", NAME.upper()),
                       ("@X_START@", ", ".join(repr(float(v)) for v in x0)),
                       ("@TARGET@", "3.141592653589793 / 30.0 * sin(t)")):
        source = source.replace(key, value)
    (folder / "long_run.c").write_text(source)
    out = {}
    for real in ("double", "float"):
        exe = folder / f"long_run_{real}"
        result = subprocess.run(["gcc", *STRICT, "-O2", f"-Dcasadi_real={real}", f"-I{folder}",
                                 str(folder / "long_run.c"), str(folder / f"{NAME}_api.c"),
                                 str(folder / f"{NAME}.c"), "-lm", "-o", str(exe)],
                                capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", result.stderr
        out[real] = exe
    return out


def _minutes(exe, minutes: int, seed: int, positions: bool) -> np.ndarray:
    """``(minutes, 3)``: pole RMS (rad), peak |cart| (m), peak |force| (N) of each minute."""
    run = subprocess.run([str(exe), str(minutes), str(seed), "1" if positions else "0"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-1000:] + run.stderr[-1000:]
    rows = [line.split() for line in run.stdout.splitlines() if line.startswith("minute")]
    assert len(rows) == minutes, run.stdout[-1000:]
    return np.array([[float(r[3]), float(r[5]), float(r[7])] for r in rows])


@pytest.mark.parametrize("real", ["double", "float"])
def test_an_hour_of_closed_loop_tracks_in_its_last_minute_as_in_its_first(programs, real):
    """3.6e6 periods (an hour; 172 times the LQR table's switch time of 20.9 s) of the compiled
    controller on the nominal plant with the design's noise: every call returns OK, and the
    last minute tracks as the first (pole RMS within 15 %; measured 3.81e-3 and 3.83e-3 rad in
    double, the same to 3 digits in float), the cart on its ±1.5 m rail, the force within its
    20 N limit (measured 3.7-3.9 N)."""
    per_minute = _minutes(programs[real], 60, 7, positions=False)
    rms, cart, force = per_minute.T
    assert rms[0] < 5e-3 and abs(rms[-1] - rms[0]) < 0.15 * rms[0], (rms[0], rms[-1])
    assert np.max(rms) < 2.0 * rms[0], rms  # no minute falls behind
    assert np.max(cart) < 1.5 and np.max(force) < 20.0, (np.max(cart), np.max(force))


@pytest.mark.parametrize("real", ["double", "float"])
def test_300_s_from_the_encoders(programs, real):
    """300 s from the encoder positions only (ctrl_start_q, then ctrl_step_q): the velocity
    estimator and the continuation together; every minute's RMS within 25 % of the first."""
    rms = _minutes(programs[real], 5, 9, positions=True)[:, 0]
    assert rms[0] < 5e-3 and np.all(np.abs(rms - rms[0]) < 0.25 * rms[0]), rms


def test_float_and_double_agree_over_an_hour(programs):
    """The float build's time is exact (an integer phase): its per-minute RMS follows double's
    to 2 % over the whole hour (a float seconds counter loses a quarter of a period at one hour)."""
    a = _minutes(programs["double"], 60, 11, positions=False)[:, 0]
    b = _minutes(programs["float"], 60, 11, positions=False)[:, 0]
    assert np.max(np.abs(b - a) / a) < 0.02, np.max(np.abs(b - a) / a)


def test_periodic_costate_satisfies_21_by_a_second_method(builds):
    """The periodic costate (monodromy) against (21) with P∞ integrated backward over six
    periods from zero (DOP853): equal to 1e-8 relative on every shipped design."""
    for name, b in builds.items():
        cont = b.reference.continuation
        assert cont.kind == "periodic", name
        assert periodic_costate_check(b.lqr, cont) < 1e-8, name


def test_continuation_is_continuous_and_periodic(cart):
    """The table at the switch time from both sides, and one period later, agree: the plan's
    blocks exactly (the closure starts at the plan's value at t_s), the gains to the 1e-3 of
    the steady-state rule, F_η to its switch jump; the table repeats with period P."""
    table, cont = cart.reference.table, cart.reference.continuation
    t_s, P = cont.t_switch, cont.period
    before, after = (np.array(table(t)).ravel() for t in (t_s, t_s + 1e-9))
    plan = slice(3, 6)  # q_ad, dq_ad, v of the cart
    np.testing.assert_allclose(after[plan], before[plan], rtol=0, atol=1e-6)
    assert np.max(np.abs(after[:2] - before[:2]) / before[:2]) < 1e-3
    assert abs(after[2] - before[2]) <= cont.jump["F_eta"] + 1e-6
    for t in np.linspace(t_s + 0.1, t_s + 3 * P, 7):
        np.testing.assert_allclose(np.array(table(t + 11 * P)).ravel(),
                                   np.array(table(t)).ravel(), rtol=1e-9, atol=1e-9)
    rows = cont.rows
    np.testing.assert_array_equal(rows[0], rows[-1])
    assert cont.residual["q_ad"] == pytest.approx(2.66e-3, rel=0.05)  # the cart's drift


def test_controller_past_the_switch_equals_the_independent_implementation(cart):
    """controller_step at times past the switch (up to an hour) against the numpy controller,
    which wraps the time with math.fmod and reads the recorded periodic rows itself."""
    c = cart.controller
    rng = np.random.default_rng(4)
    xc = c.start_state(np.array([0.1, 0.02, -0.3, 0.1]))
    for t in [20.95, 21.5, 27.2, 33.0, 100.0, 1234.5678, 3599.999]:
        x = rng.normal(0, [0.5, 0.05, 0.5, 0.2])
        xc_next, tau = (np.array(v).ravel() for v in c.step(xc, x, t))
        ref_xc, ref_tau = reference_step(cart, c, xc, x, t)
        assert abs(tau[0] - ref_tau) <= 1e-9 * (1 + abs(ref_tau)), t
        assert np.max(np.abs(xc_next - ref_xc) / (1 + np.abs(ref_xc))) < 1e-9, t
        xc = xc_next


def test_period_is_detected_declared_or_refused():
    """'auto' finds the smallest common period of the trigonometric terms; a declared period is
    checked against the target; a target without a period that is still moving is refused."""
    def period(text, declared="auto"):
        return target_period(make_target(text, 1.0, 1.0), declared, 0.0, 22.0)

    assert period("pi/30*sin(t)") == (2 * math.pi, "detected")
    assert period("0.1*sin(2*t) + 0.05*cos(3*t + 1)")[0] == pytest.approx(2 * math.pi)
    assert period("0.1*sin(t/2)")[0] == pytest.approx(4 * math.pi)
    assert period("0.1*exp(-t)") == (None, "rest")
    assert period("0.1*t*sin(t)") == (None, "rest")  # no period: not detected
    assert period("pi/30*sin(t)", 4 * math.pi) == (4 * math.pi, "declared")  # a multiple is one
    assert sorted(_trig_periods("sin(t) + tan(2*t)")) == pytest.approx([math.pi / 2, 2 * math.pi])
    with pytest.raises(ValidationError, match=r"plan\.period: 3\.0 s is not a period"):
        period("pi/30*sin(t)", 3.0)
    with pytest.raises(ValidationError, match=r"plan\.period: 'often'"):
        period("pi/30*sin(t)", "often")
    with pytest.raises(ValidationError, match=r"plan\.period: -1"):
        period("pi/30*sin(t)", -1.0)


def _cart(designs, **plan):
    d = designs[NAME]
    options = dict(q_bd="pi/30*sin(t)", k1=64.0, k2=16.0, dq0=[None, 0.0])
    options.update(plan)
    return make_design("continued", d.robot, lqr=dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0,
                                                      tf=12.0, step=0.01), plan=options)


def test_a_moving_target_without_a_period_is_refused(designs):
    """plan.period None with a sine target: holding its last value would ask for a constant
    acceleration; refused, naming plan.period."""
    from pjnn_sym.pipeline import build
    with pytest.raises(ValidationError, match=r"plan\.period: the target 'pi/30\*sin\(t\)' has "
                                              r"no period and the plan is not at rest"):
        build(_cart(designs, period=None))


def test_a_horizon_shorter_than_a_period_is_refused(designs):
    """Four seconds of LQR cannot hold a period of 2π s of steady-state gains."""
    d = designs[NAME]
    from pjnn_sym.pipeline import build
    brief = make_design("brief", d.robot, lqr=dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=6.0,
                                                   step=0.01),
                        plan=dict(q_bd="pi/30*sin(t)", k1=64.0, k2=16.0, dq0=[None, 0.0]))
    with pytest.raises(ValidationError, match=r"lqr\.tf: 6 s leaves \[0, 4\.9\] s of "
                                              r"steady-state gains, shorter than the target's "
                                              r"period 6\.28319 s"):
        build(brief)


def test_a_target_at_rest_is_held(designs):
    """A target without a period whose plan is at rest at the switch (the pole upright, the
    cart still) is held: past the switch the controller reads the table at t_s. A target that
    settles to a lean is refused (holding a lean asks for a constant acceleration)."""
    from pjnn_sym.pipeline import build
    b = build(_cart(designs, q_bd="0*t", dq0=[0.0, 0.0]))
    cont = b.reference.continuation
    assert cont.kind == "hold" and cont.period is None and cont.source == "rest"
    at_switch = np.array(b.reference.table(cont.t_switch)).ravel()
    for t in (cont.t_switch + 0.5, 100.0, 3600.0):
        np.testing.assert_array_equal(np.array(b.reference.table(t)).ravel(), at_switch)
    with pytest.raises(ValidationError, match=r"plan\.period: the target '0\.05\*\(1 - "
                                              r"exp\(-t\)\)' has no period"):
        build(_cart(designs, q_bd="0.05*(1 - exp(-t))", dq0=[0.0, 0.0]))


def test_a_period_of_whole_ticks_reads_the_periodic_rows_in_c(designs, tmp_path):
    """A target of period 2 s (2000 ticks): at every whole period past the switch the C API's
    integer phase is 0, and it reads the periodic row there as the CasADi function does at
    t = k dt (not the finite table at t_s, which differs by the switch jump)."""
    import ctypes

    from pjnn_sym.pipeline import build
    d = designs[NAME]
    design = make_design("whole", d.robot, lqr=dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0,
                                                    tf=12.0, step=0.005),
                         plan=dict(q_bd="0.05*sin(pi*t)", k1=64.0, k2=16.0, dq0=[None, 0.0]),
                         controller=dict(dt=0.001, noise=[0.01, 0.001], order=2, order_v=2))
    b = build(design)
    cont = b.reference.continuation
    assert cont.period == pytest.approx(2.0) and cont.k_switch == 10900
    folder = codegen.write(codegen.generate(b), tmp_path / "whole")
    subprocess.run(["make", "-s", "-C", str(folder), "libwhole.so"], check=True,
                   capture_output=True, text=True)
    lib = ctypes.CDLL(str(folder / "libwhole.so"))
    real_p = ctypes.POINTER(ctypes.c_double)
    lib.whole_ctrl_step.argtypes = [ctypes.c_void_p, real_p, ctypes.c_uint64, real_p]
    lib.whole_ctrl_start.argtypes = [ctypes.c_void_p, real_p]
    buffer = ctypes.create_string_buffer(1 << 20)
    x = np.array([0.0, 0.01, 0.0, 0.0])
    assert lib.whole_ctrl_start(buffer, x.ctypes.data_as(real_p)) == 0
    c = b.controller
    for k in (cont.k_switch + 2000, cont.k_switch + 2000 * 7, cont.k_switch + 2000 * 1800):
        xc = np.frombuffer(buffer, dtype=float, count=c.nxc).copy()
        tau = np.zeros(1)
        assert lib.whole_ctrl_step(buffer, x.ctypes.data_as(real_p), k,
                                   tau.ctypes.data_as(real_p)) == 0
        def force(t):
            return float(np.array(c.step(xc, x, t)[1]).ravel()[0])

        periodic, finite = force(cont.t_switch + cont.period), force(cont.t_switch)
        assert abs(tau[0] - periodic) < 1e-12 * (1 + abs(periodic)), (k, tau[0], periodic)
        assert abs(finite - periodic) > 1e-6  # the test tells the two rows apart


def test_five_minutes_behind_the_certified_rig(cart):
    """The certificate's paths are 20 s long; the rig's are not. 300 s behind the certified rig
    (20 ms of lag, cart friction, encoders, two periods of delay) at 2x the design's noise on the
    nominal plant and the envelope's worst corner, 10 paths each: none falls or leaves the rail,
    and the last minute tracks as [5, 60] s (within 50 %). Behind 30 ms every nominal path fell
    between 119 and 129 s, which no 20 s certificate sees."""
    from pjnn_sym import runner
    from pjnn_sym.campaign import CampaignSpec, setup
    from pjnn_sym.certify import _run, measurement_of

    d = cart.design
    prog = runner.artefact_program(codegen.generate(cart), cart, measurement_of(cart))
    plants = ("nominal", "cart.mass=-10%,pole.mass=-10%,pole.length=-5%")
    rms = {}
    for window in ((5.0, 60.0), (240.0, 300.0)):
        spec = CampaignSpec(paths=10, mismatch=plants, noise_scale=(2.0,), seed=5, t_end=300.0,
                            window=window, start=0.05, rig=d.envelope.rig)
        results = _run(prog, setup(cart, spec), spec, "threads", None, False, NAME)
        for point, r in results.items():
            assert not (r["metrics"][:, 0] > 0.5).any(), (plants[point], window)
            assert r["min"][:, 0].min() > -1.5 and r["max"][:, 0].max() < 1.5
            rms[point, window] = float(np.mean(r["metrics"][:, 2]))
    for point in range(2):
        first, last = rms[point, (5.0, 60.0)], rms[point, (240.0, 300.0)]
        assert last < 1.5 * first and first < 1.5e-2, (plants[point], first, last)
