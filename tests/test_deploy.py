"""The deployment contract of a generated folder: the typed C API, the demo and its
`make check`, single precision, sanitizers, valgrind, a fuzz test of ctrl_step, CMake, and the
C demo against the Python simulation on the same dW."""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import subprocess
import textwrap

import numpy as np
import pytest

from pjnn_sym import ValidationError, codegen, deploy
from pjnn_sym.plan import rig_start
from pjnn_sym.plausible import plausibility_bounds
from pjnn_sym.plots import read_demo_csv
from pjnn_sym.sde import plant_step
from pjnn_sym.simulate import simulate

STRICT = "-std=c99 -Wall -Wextra -Werror -pedantic"
SANITIZE = "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
NAME = "cart_pendulum"


def _make(path, *targets, cflags="-O2 " + STRICT, ldflags="", env=None):
    return subprocess.run(["make", "-s", "-C", str(path), f"CFLAGS={cflags}",
                           f"LDFLAGS={ldflags}", *targets], capture_output=True, text=True,
                          env=env)


@pytest.fixture(scope="module")
def cart(builds):
    return builds[NAME]


@pytest.fixture(scope="module")
def folder(cart, tmp_path_factory):
    """The design's folder, generated afresh and built (double) with the strict flags."""
    path = codegen.write(codegen.generate(cart), tmp_path_factory.mktemp("deploy") / NAME)
    result = _make(path, "all")
    assert result.returncode == 0 and result.stderr == "", result.stderr
    check = _make(path, "check")  # writes the demo's CSV, which several tests read
    assert check.returncode == 0, check.stderr
    return path


@pytest.fixture(scope="module")
def api(folder):
    lib = ctypes.CDLL(str(folder / f"lib{NAME}.so"))
    real_p = ctypes.POINTER(ctypes.c_double)
    lib.cart_pendulum_ctrl_reset.argtypes = [ctypes.c_void_p]
    lib.cart_pendulum_ctrl_reset.restype = ctypes.c_int
    lib.cart_pendulum_ctrl_step.argtypes = [ctypes.c_void_p, real_p, ctypes.c_uint64, real_p]
    lib.cart_pendulum_ctrl_step.restype = ctypes.c_int
    lib.cart_pendulum_ctrl_start.argtypes = [ctypes.c_void_p, real_p]
    lib.cart_pendulum_ctrl_start.restype = ctypes.c_int
    lib.cart_pendulum_ctrl_step_q.argtypes = [ctypes.c_void_p, real_p, ctypes.c_uint64, real_p]
    lib.cart_pendulum_ctrl_step_q.restype = ctypes.c_int
    lib.cart_pendulum_ctrl_start_q.argtypes = [ctypes.c_void_p, real_p]
    lib.cart_pendulum_ctrl_start_q.restype = ctypes.c_int
    lib.cart_pendulum_ctrl_estimate.argtypes = [ctypes.c_void_p, real_p]
    lib.cart_pendulum_ctrl_estimate.restype = ctypes.c_int
    return lib


def _vector(values):
    values = np.ascontiguousarray(values, dtype=float)
    return values, values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Ctrl:
    """A cart_pendulum_ctrl in a Python-owned buffer (the struct starts with xc)."""

    def __init__(self, api, nxc):
        self.api, self.nxc = api, nxc
        self.buffer = ctypes.create_string_buffer(1 << 20)

    def reset(self):
        self.api.cart_pendulum_ctrl_reset(self.buffer)

    def start(self, x=(0.0, 0.0, 0.0, 0.0)):
        _, xp = _vector(x)
        return self.api.cart_pendulum_ctrl_start(self.buffer, xp)

    @property
    def xc(self):
        return np.frombuffer(self.buffer, dtype=float, count=self.nxc).copy()

    def step(self, x, k, n_u=1):
        """One period at the tick ``k`` (t = k dt)."""
        _, xp = _vector(x)
        tau, tp = _vector(np.full(n_u, 123.0))
        rc = self.api.cart_pendulum_ctrl_step(self.buffer, xp, k, tp)
        return rc, tau


def test_api_header_and_source_compile_strictly(folder, tmp_path):
    for compiler in ("gcc", "clang"):
        if shutil.which(compiler) is None:
            continue
        for real in ("", "-Dcasadi_real=float"):
            result = subprocess.run([compiler, *STRICT.split(), real or "-O2", "-O2", "-c",
                                     str(folder / f"{NAME}_api.c"), "-o",
                                     str(tmp_path / "api.o")], capture_output=True, text=True)
            assert result.returncode == 0 and result.stderr == "", (compiler, real, result.stderr)
    header = (folder / f"{NAME}_api.h").read_text()
    for macro in ("NQ 2", "NU 1", "NX 4", "NXC ", "DT ((casadi_real)0.001)",
                  "K_SWITCH UINT64_C(20900)", "T_SWITCH ((casadi_real)20.9)",
                  "PERIOD ((casadi_real)6.283185307", "OK 0",
                  "E_INPUT 1", "E_TIME 2", "E_OUTPUT 3", "E_RANGE 4", "E_NULL 5", "E_START 6",
                  "X_MIN_0 ((casadi_real)-2.25)", "X_MAX_0 ((casadi_real)2.25)", "TAU_MAX_0 ((casadi_real)20.0)",
                  "Q_MIN_0 ((casadi_real)-1.5)", "Q_MAX_0 ((casadi_real)1.5)"):
        assert f"#define CART_PENDULUM_{macro}" in header, macro
    assert "CART_PENDULUM_Q_MIN_1" not in header  # the pole has no travel limit
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["limits"]["effort"] == [20.0] and manifest["limits"]["effort_units"] == ["N"]
    assert manifest["limits"]["position"] == [[-1.5, 1.5], None]
    outer = manifest["controller"]["outer_loop"]
    assert outer["omega"] == 1.3 and outer["predict"] is True
    assert outer["lean_gain"][0] == pytest.approx(1 / 9.81, rel=1e-9)  # 10 digits (ledger)
    assert manifest["plan"]["dq0"][0] == pytest.approx(-1.0143, abs=1e-3)
    assert manifest["plan"]["dq0_chosen"] == [True, False]


def test_typed_step_equals_the_casadi_function(cart, api):
    """ctrl_step at increasing ticks, before the switch and up to an hour past it, against
    controller_step at t = k dt, and past the switch at the C API's integer phase, which equals
    the CasADi function's own continuation t_s + fmod(t - t_s, P) to 1e-11 s."""
    c = cart.controller
    ctrl = Ctrl(api, c.nxc)
    ctrl.reset()
    assert np.array_equal(ctrl.xc, c.xc0)
    assert ctrl.start() == 0
    rng = np.random.default_rng(21)
    worst = 0.0
    ticks = np.cumsum(rng.integers(1, 36000, 200))  # to about an hour, across the switch
    assert ticks[0] < 20900 < ticks[-1] and ticks[-1] > 3.0e6
    cont = cart.reference.continuation
    fixed = deploy.period_ticks(cont.period, 0.001)
    for k in ticks:
        x = np.clip(rng.normal(0, [1.0, 0.1, 1.0, 0.5]), -2.0, 2.0)  # inside the bounds
        t = 0.001 * float(k)
        if k > cont.k_switch:  # the API's phase, in exact integers: the CasADi function's own
            phase = ((int(k) - cont.k_switch) << deploy.PHASE_BITS) % fixed
            t_api = cont.t_switch + (phase >> 32) * 0.001 + (phase & 0xFFFFFFFF) * (0.001 / 2 ** 32)
            assert abs(t_api - (cont.t_switch + math.fmod(t - cont.t_switch, cont.period))) < 1e-11
            t = t_api  # (Γ = 1e6 turns the 1e-13 s of a double t at an hour into 1e-10 of W)
        before = ctrl.xc
        rc, tau = ctrl.step(x, int(k))
        xc_next, tau_ref = (np.array(v).ravel() for v in c.step(before, x, t))
        assert rc == 0 and abs(tau[0]) <= 20.0  # the actuator limit holds in the compiled C
        worst = max(worst, float(np.max(np.abs(ctrl.xc - xc_next) / (1 + np.abs(xc_next)))),
                    float(np.max(np.abs(tau - tau_ref) / (1 + np.abs(tau_ref)))))
    assert worst < 1e-12, worst


@pytest.mark.parametrize("bad, code", [
    (dict(x=(0, math.nan, 0, 0)), 1), (dict(x=(math.inf, 0, 0, 0)), 1),
    (dict(x=(0, 0, 0, -math.inf)), 1), (dict(k=49), 2), (dict(k=0), 2), (dict(k=10), 2),
    (dict(x=(1e300, 0.1, 1e300, 1e300)), 4), (dict(x=(0, 0, 1e30, 0)), 4),
    (dict(x=(1e10, 0, 0, 0)), 4), (dict(x=(0, 0, 0, -1e3)), 4), (dict(x=(2.3, 0, 0, 0)), 4),
])
def test_bad_sample_leaves_the_state_untouched(cart, api, bad, code):
    """After 50 periods (ticks 0-49): a bad sample, or a tick that does not advance (the last
    one again, or an earlier one), is refused with zero effort and the state untouched; the
    next good tick is then accepted."""
    ctrl = Ctrl(api, cart.controller.nxc)
    ctrl.reset()
    assert ctrl.start() == 0
    for k in range(50):  # move the weights away from their start first
        assert ctrl.step([0.0, 0.02, 0.0, 0.0], k)[0] == 0
    before = ctrl.buffer.raw[:]
    rc, tau = ctrl.step(bad.get("x", (0.0, 0.02, 0.0, 0.0)), bad.get("k", 50))
    assert rc == code
    assert np.all(tau == 0.0)
    assert ctrl.buffer.raw[:] == before
    assert ctrl.step([0.0, 0.02, 0.0, 0.0], 50)[0] == 0


def test_a_controller_that_was_not_started_is_refused(cart, api):
    """The documented wrong order, reset and no start (and a zeroed struct, as a static one
    is), is refused at every tick with E_START and zero effort, the state untouched; after
    ctrl_start the same call is accepted. A start refused for an implausible sample leaves the
    controller not started."""
    c = cart.controller
    x = np.array([0.0, 0.02, 0.0, 0.0])
    for prepare in ("reset", "zeroed", "bad start"):
        ctrl = Ctrl(api, c.nxc)
        if prepare == "reset":
            ctrl.reset()
        elif prepare == "bad start":
            assert ctrl.start([9.0, 0.0, 0.0, 0.0]) == 4
        before = ctrl.buffer.raw[:]
        for k in (0, 1, 2, 20900, 10 ** 9):
            rc, tau = ctrl.step(x, k)
            assert rc == 6 and tau[0] == 0.0, (prepare, k, rc)
        assert ctrl.buffer.raw[:] == before
        _, qp = _vector(x[:2])
        tau, tp = _vector([123.0])
        assert api.cart_pendulum_ctrl_step_q(ctrl.buffer, qp, 0, tp) == 6 and tau[0] == 0.0
        assert ctrl.start(x) == 0
        rc, tau = ctrl.step(x, 0)
        assert rc == 0 and tau[0] != 0.0


def test_plausibility_bounds_are_the_manifests_and_the_headers(cart, folder):
    """The bounds the C checks are those of plausible.py (computed once, by the control stage),
    in the manifest and in the header."""
    bounds = cart.bounds
    assert bounds == plausibility_bounds(cart.design, cart.dynamics, cart.plan)
    manifest = json.loads((folder / "manifest.json").read_text())["limits"]["plausible"]
    assert manifest["x_min"] == list(bounds.lower) and manifest["x_max"] == list(bounds.upper)
    header = (folder / f"{NAME}_api.h").read_text()
    for k, (lo, hi) in enumerate(zip(bounds.lower, bounds.upper)):
        assert f"#define CART_PENDULUM_X_MIN_{k} ((casadi_real){lo!r})" in header
        assert f"#define CART_PENDULUM_X_MAX_{k} ((casadi_real){hi!r})" in header
    # declared travel [-1.5, 1.5] m widened by a quarter of its span; the pole: the plan's range
    # plus one turn; speeds: 2 sqrt(2 a d) from the dynamics at rest (no velocity declared)
    assert bounds.lower[0] == -2.25 and bounds.upper[0] == 2.25
    assert bounds.upper[1] == pytest.approx(2 * math.pi, abs=0.4)
    assert 5.0 < bounds.upper[2] < 50.0 and 20.0 < bounds.upper[3] < 200.0


@pytest.mark.parametrize("k", range(4))
def test_each_component_is_checked_against_its_bound(cart, api, k):
    """Just inside a bound is a sample (OK); just outside is E_RANGE with tau = 0 and the
    controller untouched; ctrl_start refuses it too."""
    bounds = cart.bounds
    ctrl = Ctrl(api, cart.controller.nxc)
    for side, edge in ((-1, bounds.lower[k]), (1, bounds.upper[k])):
        assert ctrl.start() == 0
        for step in range(20):
            assert ctrl.step([0.0, 0.02, 0.0, 0.0], step)[0] == 0
        x = np.zeros(4)
        x[k] = edge - side * 1e-9 * max(1.0, abs(edge))
        rc, _ = ctrl.step(x, 50)
        assert rc == 0, (k, side, rc)
        before = ctrl.buffer.raw[:8 * ctrl.nxc]
        x[k] = edge + side * 1e-9 * max(1.0, abs(edge))
        rc, tau = ctrl.step(x, 51)
        assert rc == 4 and tau[0] == 0.0 and ctrl.buffer.raw[:8 * ctrl.nxc] == before
        _, xp = _vector(x)
        assert api.cart_pendulum_ctrl_start(ctrl.buffer, xp) == 4
        assert np.array_equal(ctrl.xc, cart.controller.xc0)  # refused: reset, not started
        assert ctrl.step(np.zeros(4), 52)[0] == 6


def test_the_closed_loop_stays_well_inside_the_bounds(cart):
    """Eight noisy paths of 20 s at twice the design's noise, from the rig at rest with the pole
    tilted 0.05 rad and a bumpless start (ctrl_start): the cart stays on its rail, inside its
    bound, and the pole angle and both speeds under a tenth of theirs (the check catches
    impossible samples, not a wandering loop)."""
    c, config = cart.controller, cart.design.controller
    bounds = np.array(cart.bounds.upper)
    plant = plant_step(cart.dynamics, config.dt, 2 * np.asarray(config.noise), "noisy")
    x0 = rig_start(cart.plan, cart.design.reference.dq0)
    x0[1] = 0.05
    paths = simulate(c.step, c.start_state(x0), plant, x0, range(8), config.dt, cart.lqr.weights.t0,
                     cart.lqr.weights.t0 + 20.0, progress=False)
    reach = np.max(np.abs(paths.x), axis=(0, 1)) / bounds
    # the cart swings ±1.06 m on its ±1.5 m rail, whose bound is 25 % beyond: measured 0.54
    assert reach[0] < 1.5 / 2.25 and np.all(reach[1:] < 0.1), reach  # measured 0.018-0.067


def _step_q(api, ctrl, q, k):
    _, qp = _vector(q)
    tau, tp = _vector(np.full(1, 123.0))
    rc = api.cart_pendulum_ctrl_step_q(ctrl.buffer, qp, k, tp)
    return rc, tau


def test_positions_only_step_equals_estimator_then_controller(cart, api):
    """ctrl_step_q = the generated estimator on the encoder positions, then controller_step on
    its estimate, period after period (the compiled C against the CasADi Functions), and
    ctrl_estimate returns that estimate."""
    c, est = cart.controller, cart.estimator
    res = np.array(est.sensing.resolution)
    ctrl = Ctrl(api, c.nxc)
    ctrl.reset()
    assert ctrl.start() == 0
    xc, e = ctrl.xc, np.zeros(est.ne)
    t = 0.001 * np.arange(300)
    q_true = np.column_stack([0.4 * np.sin(2 * t), 0.05 * np.cos(5 * t)])
    worst, moved = 0.0, 0.0
    for k in range(len(t)):
        q = res * (np.round(q_true[k] / res) + 0.37)  # encoders with an index offset
        rc, tau = _step_q(api, ctrl, q, k)
        e, x_hat = (np.array(v).ravel() for v in est.step(e, q))
        xc, tau_ref = (np.array(v).ravel() for v in c.step(xc, x_hat, t[k]))
        estimate, ep = _vector(np.zeros(4))
        api.cart_pendulum_ctrl_estimate(ctrl.buffer, ep)
        assert rc == 0
        worst = max(worst, float(np.max(np.abs(ctrl.xc - xc) / (1 + np.abs(xc)))),
                    float(np.abs(tau - tau_ref)[0] / (1 + abs(tau_ref[0]))),
                    float(np.max(np.abs(estimate - x_hat))))
        np.testing.assert_array_equal(x_hat[:2], q)  # positions pass through, not re-snapped
        moved = max(moved, abs(x_hat[2]))
    assert worst < 1e-12 and moved > 0.5, (worst, moved)  # the cart's estimated speed ~0.8 m/s
    # struct layout: xc, xc_next, tau, e, e_next, x_hat, ...: the committed state is xc and e
    e_at = 8 * (2 * c.nxc + 1)
    # first a 1 m jump in a period (q plausible, its speed not), while the estimator runs; then
    # samples after the restart it causes
    for bad_q, k_bad, code in (([1.2, 0.0], 300, 4), ([math.nan, 0.0], 300, 1),
                               ([0.1, 0.0], 299, 2), ([1e300, 0.0], 300, 4),
                               ([0.1, 1e4], 300, 4)):
        before = ctrl.buffer.raw[:]
        rc, tau = _step_q(api, ctrl, bad_q, k_bad)
        after = ctrl.buffer.raw[:]
        assert rc == code and tau[0] == 0.0, (rc, code)
        assert after[:8 * c.nxc] == before[:8 * c.nxc]
        e_after = np.frombuffer(after[e_at:e_at + 8 * est.ne], dtype=float)
        if code == 2:  # a good sample at a tick that does not advance: the estimator holds
            assert after[e_at:e_at + 8 * est.ne] == before[e_at:e_at + 8 * est.ne]
        else:  # a bad sample restarts it (zero velocity at the next one, as after a reset)
            assert np.all(e_after == 0.0)
        estimate, ep = _vector(np.zeros(4))
        api.cart_pendulum_ctrl_estimate(ctrl.buffer, ep)
        np.testing.assert_array_equal(estimate, x_hat)  # the estimate did not move either


@pytest.mark.parametrize("outage", [1, 90, 400])
def test_positions_only_step_recovers_from_an_encoder_outage(cart, api, outage):
    """The cart moving at 0.5 m/s loses its encoders (NaN) for ``outage`` periods: every sample
    after it is accepted, and the estimate after the restart equals the generated estimator
    started from zero (not a velocity built across the gap, which exceeds its bound and would
    lock the controller out)."""
    c, est = cart.controller, cart.estimator
    ctrl = Ctrl(api, c.nxc)
    ctrl.reset()
    _, qp = _vector([-0.5, 0.0])
    assert api.cart_pendulum_ctrl_start_q(ctrl.buffer, qp) == 0
    e = np.zeros(est.ne)
    codes = []
    for k in range(100 + outage + 200):
        t = 0.001 * k
        q = np.array([-0.5 + 0.5 * t, 0.0])
        if 100 <= k < 100 + outage:
            q[0] = math.nan
            e = np.zeros(est.ne)
        rc, _ = _step_q(api, ctrl, q, k)
        codes.append(rc)
        if rc == 0:
            e, x_hat = (np.array(v).ravel() for v in est.step(e, q))
            estimate, ep = _vector(np.zeros(4))
            api.cart_pendulum_ctrl_estimate(ctrl.buffer, ep)
            np.testing.assert_allclose(estimate, x_hat, rtol=0, atol=1e-12)
    assert codes[:100] == [0] * 100 and set(codes[100:100 + outage]) == {1}
    assert codes[100 + outage:] == [0] * 200, sorted(set(codes[100 + outage:]))
    assert abs(x_hat[2] - 0.5) < 1e-6  # the speed estimate is back on the ramp


def test_manifest_records_the_sensing(cart, folder):
    data = json.loads((folder / "manifest.json").read_text())
    sensing = data["sensing"]
    assert sensing["resolution"] == [1e-4, 2 * math.pi / 4096]
    assert sensing["resolution_units"] == ["m", "rad"]
    assert sensing["cutoff_hz"] == cart.estimator.sensing.cutoff
    header = (folder / f"{NAME}_api.h").read_text()
    assert f"int {NAME}_ctrl_step_q(" in header and "CART_PENDULUM_VELOCITY_CUTOFF_HZ" in header


def test_controllers_are_independent(cart, api):
    """Two controllers stepped alternately give what each gives alone (reentrant, no globals)."""
    rng = np.random.default_rng(3)
    xs = rng.normal(0, [0.5, 0.05, 0.5, 0.2], (2, 300, 4))
    alone = []
    for j in range(2):
        ctrl = Ctrl(api, cart.controller.nxc)
        ctrl.start(xs[j, 0])
        alone.append([ctrl.step(xs[j, k], k)[1][0] for k in range(300)])
    pair = [Ctrl(api, cart.controller.nxc) for _ in range(2)]
    for j, ctrl in enumerate(pair):
        ctrl.start(xs[j, 0])
    mixed = [[], []]
    for k in range(300):
        for j in (1, 0):
            mixed[j].append(pair[j].step(xs[j, k], k)[1][0])
    assert mixed == alone


def _demo_csv(path):
    return np.loadtxt(path, delimiter=",", skiprows=1)


def test_demo_csv_columns_are_named_after_the_joints(cart, folder, tmp_path):
    """The demo's CSV: t, then q_<joint> and dq_<joint> of every joint (the passive joint last)
    and tau_<joint> of the actuated ones; read_demo_csv takes exactly that header."""
    path = folder / f"{NAME}_demo.csv"
    header = path.read_text().splitlines()[0]
    assert header == "t,q_cart,q_pole,dq_cart,dq_pole,tau_cart"
    names = cart.design.robot.joint_names
    assert header.split(",") == deploy.demo_columns(names)
    assert np.array_equal(read_demo_csv(path, names), _demo_csv(path))
    old = tmp_path / "old.csv"
    old.write_text("t,x0,x1,x2,x3,tau0\n0,0,0,0,0,0\n")
    with pytest.raises(ValidationError, match="header"):
        read_demo_csv(old, names)


def test_make_check_runs_the_closed_loop(folder):
    result = _make(folder, "check")
    assert result.returncode == 0, result.stderr
    data = _demo_csv(folder / f"{NAME}_demo.csv")
    t, pole = data[:, 0], data[:, 2]
    window = (t >= 5) & (t <= 18)
    rms = np.sqrt(np.mean((pole[window] - np.pi / 30 * np.sin(t[window])) ** 2))
    assert data.shape == (20000, 6) and rms < 4e-3, rms  # measured 2.43e-3 rad (nominal plant)


def test_demo_runs_past_the_finite_horizon(folder):
    """The demo runs 60 s, three times the LQR table's switch time: every call returns OK and
    the pole tracks as well in its last 20 s (on the continuation) as in [5, 20] s (on the
    finite-horizon tables): the two RMS within 25 % (measured 3.49e-3 and 3.57e-3 rad, 2 %)."""
    result = subprocess.run([str(folder / f"{NAME}_demo"), str(folder / "long.csv"), "60000"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    data = _demo_csv(folder / "long.csv")
    t, pole = data[:, 0], data[:, 2]
    error = pole - np.pi / 30 * np.sin(t)
    early = np.sqrt(np.mean(error[(t >= 5) & (t < 20)] ** 2))
    late = np.sqrt(np.mean(error[t >= 40] ** 2))
    assert data.shape[0] == 60000 and np.max(np.abs(data[:, 5])) < 20.0
    assert abs(late - early) < 0.25 * early, (early, late)
    none = subprocess.run([str(folder / f"{NAME}_demo"), str(folder / "x.csv"), "0"],
                          capture_output=True, text=True)
    assert none.returncode == 2 and "STEPS must be at least 1" in none.stderr


def test_api_is_single_precision_in_the_float_build(folder, tmp_path):
    """The API's own arithmetic follows casadi_real: no double promotion in the float build."""
    result = subprocess.run(["gcc", *STRICT.split(), "-O2", "-Dcasadi_real=float",
                             "-Wdouble-promotion", "-Wfloat-conversion", "-c",
                             str(folder / f"{NAME}_api.c"), "-o", str(tmp_path / "api.o")],
                            capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


def test_api_refuses_fast_math(folder, tmp_path):
    """-ffast-math would remove the non-finite checks that protect the weights: refused."""
    result = subprocess.run(["gcc", "-std=c99", "-O2", "-ffast-math", "-c",
                             str(folder / f"{NAME}_api.c"), "-o", str(tmp_path / "api.o")],
                            capture_output=True, text=True)
    assert result.returncode != 0 and "IEEE semantics" in result.stderr


def test_demo_fails_when_the_pole_falls(folder):
    """Thrown at 10 rad/s from 0.3 rad the pole passes 0.5 rad within 25 ms, before the cart can
    stop it (from 0.49 rad at rest, or 0.3 rad at 6 rad/s, the controller catches it): the demo
    exits 1 and says so."""
    result = subprocess.run([str(folder / f"{NAME}_demo"), str(folder / "fall.csv"), "3000", "1",
                             "0.3", "10"], capture_output=True, text=True)
    assert result.returncode == 1 and "fell" in result.stderr, result.stderr


def test_demo_equals_the_python_simulation_on_the_same_dW(cart, folder):
    """The C demo's dW is reproduced in Python (deploy.demo_increments): the Python simulation
    through the same CasADi Functions gives the same trajectory."""
    data = _demo_csv(folder / f"{NAME}_demo.csv")[:3000]
    dt = cart.design.controller.dt
    dW = deploy.demo_increments(3000, 2, dt)
    x0 = rig_start(cart.plan, cart.design.reference.dq0)  # the demo starts the cart at rest
    assert x0[2] == 0.0 and cart.plan.dq0[0] < -1.0
    paths = simulate(cart.controller.step, cart.controller.start_state(x0), cart.plant_step, x0,
                     [0], dt,
                     0.0, 3000 * dt, progress=False, increments=dW[None])
    x = paths.x[0, :3000]
    scale = np.max(np.abs(x), axis=0)
    assert np.max(np.abs(data[:, 1:5] - x) / scale) < 1e-10
    assert np.max(np.abs(data[:, 5] - paths.tau[0, :, 0])) < 1e-10 * np.max(np.abs(data[:, 5]))


def test_ctrl_start_equals_start_state(cart, api):
    """ctrl_start sets the reference model and the generator at the measured actuated state,
    as Controller.start_state does; a non-finite x only resets."""
    c = cart.controller
    ctrl = Ctrl(api, c.nxc)
    x = np.array([0.3, 0.04, -0.2, 0.1])
    _, xp = _vector(x)
    assert api.cart_pendulum_ctrl_start(ctrl.buffer, xp) == 0
    assert np.array_equal(ctrl.xc, c.start_state(x))
    assert not np.array_equal(ctrl.xc, c.xc0)
    _, bad = _vector([0.0, float("nan"), 0.0, 0.0])
    assert api.cart_pendulum_ctrl_start(ctrl.buffer, bad) == 1
    assert np.array_equal(ctrl.xc, c.xc0)  # reset, and not started:
    assert ctrl.step(x, 0)[0] == 6
    assert np.array_equal(np.array(c.start(x)).ravel(), c.start_state(x))
    blocks = {name: c.block(name) for name in ("q_m", "dq_m", "q_ad", "dq_ad")}
    started = c.start_state(x)
    for name, value in (("q_m", 0.3), ("dq_m", -0.2), ("q_ad", 0.3), ("dq_ad", -0.2)):
        assert started[blocks[name].offset] == value


def test_float_build_tracks_like_double(folder, tmp_path):
    """-Dcasadi_real=float builds warning-free and tracks: the pole stays within 1e-3 rad of the
    double build and its RMS within 5 % (measured 4.6e-5 rad and 0.1 %)."""
    single = tmp_path / "float"
    shutil.copytree(folder, single)
    _make(single, "clean")
    result = _make(single, "check", cflags="-O2 -Dcasadi_real=float " + STRICT)
    assert result.returncode == 0 and "warning" not in result.stderr, result.stderr
    a = _demo_csv(folder / f"{NAME}_demo.csv")
    b = _demo_csv(single / f"{NAME}_demo.csv")
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 1e-3
    t = a[:, 0]
    window = (t >= 5) & (t <= 18)
    rms = [np.sqrt(np.mean((m[window, 2] - np.pi / 30 * np.sin(t[window])) ** 2)) for m in (a, b)]
    assert abs(rms[1] - rms[0]) < 0.05 * rms[0], rms


def test_make_check_is_clean_under_sanitizers(folder, tmp_path):
    copy = tmp_path / "asan"
    shutil.copytree(folder, copy)
    _make(copy, "clean")
    result = _make(copy, "check", cflags=f"-O1 -g {SANITIZE} " + STRICT, ldflags=SANITIZE)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "runtime error" not in result.stderr and "ERROR: AddressSanitizer" not in result.stderr


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_demo_is_clean_under_valgrind(folder):
    result = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full", "--quiet",
                             str(folder / f"{NAME}_demo"), str(folder / "vg.csv"), "2000"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]


FUZZ = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "cart_pendulum_api.h"

typedef unsigned long long u64;
static u64 s = 88172645463325252ULL;
static u64 next(void) { s ^= s << 13; s ^= s >> 7; s ^= s << 17; return s; }
static double unit(void) { return (double)(next() >> 11) / 9007199254740992.0; }
static double extreme(void) {
  static const double v[] = {0.0, -0.0, 1e-310, -1e-310, 1e300, -1e300, 1.7976931348623157e308,
                             -1.7976931348623157e308, 1e-20, 3.0e5};
  return v[next() % 10];
}
static double special(void) {
  switch (next() % 3) { case 0: return NAN; case 1: return INFINITY; default: return -INFINITY; }
}

int main(void) {
  static cart_pendulum_ctrl c;
  static unsigned char before[sizeof c.xc];
  const double lim[4] = {1.0, 0.45, 5.0, 5.0};  /* the documented envelope */
  static cart_pendulum_plant plant;
  const double bound[4] = {CART_PENDULUM_X_MAX_0, CART_PENDULUM_X_MAX_1, CART_PENDULUM_X_MAX_2,
                           CART_PENDULUM_X_MAX_3};
  long k, ok = 0, input = 0, range = 0, time = 0, output = 0, fail = 0, nulls = 0;
  cart_pendulum_tick tick = 0;
  int stepped = 0;  /* a step succeeded since the last start: only then can a tick be stale */
  casadi_real x0[4] = {0}, tau0[1] = {42.0}, dW0[2] = {0}, x1[4];
  /* every NULL argument of every entry point: E_NULL, no crash, tau_a zeroed when given */
  nulls += cart_pendulum_ctrl_reset(0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_start(0, x0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_start(&c, 0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_step(0, x0, 0, tau0) == CART_PENDULUM_E_NULL && tau0[0] == 0.0;
  tau0[0] = 42.0;
  nulls += cart_pendulum_ctrl_step(&c, 0, 0, tau0) == CART_PENDULUM_E_NULL && tau0[0] == 0.0;
  nulls += cart_pendulum_ctrl_step(&c, x0, 0, 0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_step_q(0, x0, 0, tau0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_step_q(&c, 0, 0, tau0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_step_q(&c, x0, 0, 0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_estimate(0, x1) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_ctrl_estimate(&c, 0) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_plant_advance(0, x0, tau0, dW0, x1) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_plant_advance(&plant, 0, tau0, dW0, x1) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_plant_advance(&plant, x0, 0, dW0, x1) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_plant_advance(&plant, x0, tau0, 0, x1) == CART_PENDULUM_E_NULL;
  nulls += cart_pendulum_plant_advance(&plant, x0, tau0, dW0, 0) == CART_PENDULUM_E_NULL;
  if (nulls != 16) { ++fail; printf("NULL handled in %ld of 16 cases\n", nulls); }
  cart_pendulum_ctrl_start(&c, x0);
  for (k = 0; k < 100000; ++k) {
    casadi_real x[4], tau[1] = {42.0};
    cart_pendulum_tick t;
    int i, kind = (int)(next() % 8), rc, nonfinite = 0, inside = 1, implausible = 0, stale = 0;
    if (k % 200 == 0) { cart_pendulum_ctrl_start(&c, x0); tick = next() % 4000000; stepped = 0; }
    for (i = 0; i < 4; ++i) {
      x[i] = (casadi_real)((2.0 * unit() - 1.0) * lim[i]);
      if (kind == 5) x[i] = (casadi_real)extreme();
      if (kind == 6 && next() % 2) { x[i] = (casadi_real)special(); }
      if (!isfinite(x[i])) nonfinite = 1;
      if (!(fabs((double)x[i]) <= lim[i])) inside = 0;
      if (isfinite(x[i]) && fabs((double)x[i]) > bound[i]) implausible = 1;
    }
    /* ticks advance by 1 to 1000, over an hour and past the switch; kind 7 repeats the last
       tick or goes back (E_TIME) */
    t = tick + 1 + next() % 1000;
    if (kind == 7 && stepped) { t = (next() % 2) ? tick : tick / 2; stale = 1; }
    memcpy(before, c.xc, sizeof c.xc);
    rc = cart_pendulum_ctrl_step(&c, x, t, tau);
    if (rc == CART_PENDULUM_OK) { tick = t; stepped = 1; }
    if (rc == CART_PENDULUM_OK) {
      ++ok;
      if (!isfinite(tau[0])) { ++fail; printf("non-finite tau with rc 0 at case %ld\n", k); }
      for (i = 0; i < CART_PENDULUM_NXC; ++i) if (!isfinite(c.xc[i])) { ++fail; break; }
    } else {
      if (rc == CART_PENDULUM_E_INPUT) ++input;
      else if (rc == CART_PENDULUM_E_RANGE) ++range;
      else if (rc == CART_PENDULUM_E_TIME) ++time;
      else if (rc == CART_PENDULUM_E_OUTPUT) ++output;
      else { ++fail; printf("unknown code %d\n", rc); }
      if (tau[0] != 0.0 || memcmp(before, c.xc, sizeof c.xc) != 0) {
        ++fail; printf("state or tau touched on code %d at case %ld\n", rc, k);
      }
    }
    if (stale && rc != CART_PENDULUM_E_TIME) { ++fail; printf("stale tick %ld answered %d\n", k, rc); }
    if (!stale && nonfinite && rc != CART_PENDULUM_E_INPUT) { ++fail; printf("non-finite accepted %ld\n", k); }
    if (!stale && !nonfinite && implausible && rc != CART_PENDULUM_E_RANGE) {
      ++fail; printf("implausible case %ld answered %d\n", k, rc);
    }
    if (!stale && !nonfinite && inside && rc != 0) {
      ++fail; printf("in-envelope case %ld rejected with %d\n", k, rc);
    }
  }
  printf("cases 100000 ok %ld input %ld range %ld time %ld output %ld failures %ld\n", ok, input,
         range, time, output, fail);
  return fail != 0;
}
"""


@pytest.mark.parametrize("real", ["double", "float"])
def test_fuzz_ctrl_step(folder, tmp_path, real):
    """10^5 random and extreme samples (NaN, ±Inf, ±1e300, denormals, ticks that do not advance)
    under ASan + UBSan: no crash; a code for every non-finite input with tau = 0 and the state
    untouched; E_RANGE for every finite sample past its plausibility bound; E_TIME for every
    repeated or earlier tick; E_NULL for every NULL argument of every entry point; finite
    outputs for every finite input inside the documented envelope (|x| <= 1 m, |θ| <= 0.45 rad,
    |ẋ|, |θ̇| <= 5) at any advancing tick up to an hour, also past the switch, from states
    reached through sequences of 200 such steps."""
    (tmp_path / "fuzz.c").write_text(textwrap.dedent(FUZZ))
    exe = tmp_path / "fuzz"
    sources = [str(tmp_path / "fuzz.c"), str(folder / f"{NAME}_api.c"), str(folder / f"{NAME}.c")]
    single = ["-Dcasadi_real=float"] if real == "float" else []
    build = subprocess.run(["gcc", *STRICT.split(), "-O1", "-g", *SANITIZE.split(), *single,
                            f"-I{folder}", *sources, "-o", str(exe), "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and "runtime error" not in run.stderr, run.stdout[-2000:] + run.stderr[-2000:]
    counts = dict(zip(run.stdout.split()[-12::2], map(int, run.stdout.split()[-11::2])))
    assert counts["failures"] == 0 and counts["ok"] > 50000 and counts["input"] > 10000, counts
    assert counts["time"] > 10000, counts
    # the finite extremes past the bounds: 3e5, and in double also 1e300 and DBL_MAX (in float
    # those overflow to inf and are E_INPUT)
    assert counts["range"] > (5000 if real == "double" else 500), counts


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_cmake_add_subdirectory(folder, tmp_path):
    project = tmp_path / "firmware"
    shutil.copytree(folder, project / NAME, ignore=shutil.ignore_patterns("*.o", "*.a", "*.so",
                                                                          "*_demo", "*.csv"))
    (project / "CMakeLists.txt").write_text(textwrap.dedent(f"""\
        cmake_minimum_required(VERSION 3.13)
        project(firmware C)
        add_subdirectory({NAME})
        add_executable(loop loop.c)
        target_link_libraries(loop PRIVATE {NAME})
        """))
    (project / "loop.c").write_text(textwrap.dedent("""\
        #include "cart_pendulum_api.h"
        int main(void) {
          static cart_pendulum_ctrl c;
          casadi_real x[CART_PENDULUM_NX] = {0}, tau[CART_PENDULUM_NU];
          cart_pendulum_ctrl_start(&c, x);
          return cart_pendulum_ctrl_step(&c, x, 0, tau);
        }
        """))
    build = tmp_path / "build"
    for command in (["cmake", "-S", str(project), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                    ["cmake", "--build", str(build), "-j", "2"]):
        result = subprocess.run(command, capture_output=True, text=True)
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert subprocess.run([str(build / "loop")]).returncode == 0
    test = subprocess.run(["ctest", "--test-dir", str(build / NAME), "--output-on-failure"],
                          capture_output=True, text=True)
    assert test.returncode == 0, test.stdout[-2000:]


# the C demo's pole RMS over [5, 18] s on the nominal plant with the design's noise, rad: measured
# 5.8e-4 (cart), 3.2e-4 (gantry) and 1.9e-3 (rail arm, where adaptation is nearly off, README)
# the cart on its rail: measured 2.43e-3 rad (double and float; 5.8e-4 before the outer loop)
DEMO_RMS_BOUND = {"cart_pendulum": 4e-3, "gantry_pendulum": 2e-3, "rail_arm": 5e-3}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DEMO_RMS_BOUND))
@pytest.mark.parametrize("real", ["double", "float"])
def test_every_design_with_a_controller_passes_make_check(builds, tmp_path, name, real):
    """The deployment files are generic: the gantry (n - 1 = 2 actuated joints) and the rail arm
    (n - 1 = 3, from URDF) build strictly and their C demos track too, in double and in float."""
    path = codegen.write(codegen.generate(builds[name]), tmp_path / name)
    flags = "-O2 " + STRICT + (" -Dcasadi_real=float" if real == "float" else "")
    result = _make(path, "check", cflags=flags)
    assert result.returncode == 0 and "warning" not in result.stderr, result.stderr
    csv = path / f"{name}_demo.csv"
    assert csv.read_text().split("\n", 1)[0].split(",") == deploy.demo_columns(
        builds[name].design.robot.joint_names)
    data = _demo_csv(csv)
    n = builds[name].dynamics.n
    t, pole = data[:, 0], data[:, n]
    window = (t >= 5) & (t <= 18)
    rms = np.sqrt(np.mean((pole[window] - np.pi / 30 * np.sin(t[window])) ** 2))
    print(f"\n{name} ({real}) C demo pole RMS over [5, 18] s: {rms:.3g} rad")
    assert rms < DEMO_RMS_BOUND[name], rms
