"""Stage 'sde' and the Monte Carlo simulation: the Euler–Maruyama stepper converges with strong
order 1, paths are reproducible from their seeds, ``simulate`` equals a plain loop, and the
compiled C closed loop equals the CasADi one on the same Brownian increments."""

from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from conftest import design_path, relative_error
from pjnn_sym import codegen
from pjnn_sym.workflow import load_design
from pjnn_sym.dynamics import derive
from pjnn_sym.sde import brownian_increments, plant_step
from pjnn_sym.simulate import simulate

NAME = "cart_pendulum"
X0 = np.array([0.0, 0.05, 0.0, 0.0])  # cart at 0, pole 0.05 rad from upright, at rest


@pytest.fixture(scope="module")
def cart_pendulum(builds):
    return builds[NAME]


@pytest.fixture(scope="module")
def compiled(cart_pendulum, tmp_path_factory):
    """The design's generated C, built with its own Makefile, loaded as CasADi externals."""
    folder = codegen.generate(cart_pendulum)
    path = codegen.write(folder, tmp_path_factory.mktemp("sde_c") / NAME)
    subprocess.run(["make", "-s", "-C", str(path)], check=True, capture_output=True, text=True)
    library = str(path / f"lib{NAME}.so")
    return {fn: ca.external(f"{NAME}_{fn}", library)
            for fn in ("controller_init", "controller_step", "plant_step")}


# --------------------------------------------------------------------------- strong order


def _stabilising_gain(d) -> np.ndarray:
    """LQR gain of the cart-pendulum linearised at rest, upright (keeps the paths bounded)."""
    x = ca.vertcat(d.q, d.dq)
    f = ca.vertcat(d.dq, d.ddq)
    linear = ca.Function("linearisation", [d.q, d.dq, d.tau_a],
                         [ca.jacobian(f, x), ca.jacobian(f, d.tau_a)])
    A, B = (np.array(m) for m in linear(np.zeros(d.n), np.zeros(d.n), np.zeros(d.n - 1)))
    P = scipy.linalg.solve_continuous_are(A, B, np.diag([100.0, 1e5, 1.0, 10.0]), np.eye(1))
    return B.T @ P


def test_euler_maruyama_has_strong_order_one():
    """E|x_dt(T) - x_ref(T)| on one Brownian path per seed falls like dt¹: the diffusion
    [0; M(q)⁻¹Σ] acts on q̇ only and depends on q only, so EM is Milstein here (order 1, not ½).

    The noise is large (pole angle spread ≈ 0.27 rad at T, up to 0.94 rad), so that M(q)⁻¹
    really varies along the paths; an LQR feedback keeps the pole from falling."""
    d = derive(load_design(design_path(NAME)).robot)
    n = d.n
    noise = np.array([2.0, 0.2])  # N/√s on the cart, N·m/√s on the pole
    K = ca.DM(_stabilising_gain(d))
    T, levels, paths = 0.5, 12, 200
    dt_ref = T / 2**levels
    # (steps, n, paths): one seeded Brownian path per path on the fine grid
    fine = np.stack([brownian_increments(1000 + i, 2**levels, n, dt_ref) for i in range(paths)],
                    axis=2)

    def final_states(k: int) -> np.ndarray:
        """x(T) of every path with dt = dt_ref 2^k, the fine increments summed in blocks."""
        dt, steps = dt_ref * 2**k, 2 ** (levels - k)
        step = plant_step(d, dt, noise)
        x, w = ca.SX.sym("x", 2 * n), ca.SX.sym("w", n)
        closed = ca.Function("closed", [x, w], [step(x, -K @ x, w)])
        fn = closed.mapaccum(steps).map(paths)
        dW = fine.reshape(steps, 2**k, n, paths).sum(axis=1)  # same Brownian path, coarser
        out = np.array(fn(np.tile(X0[:, None], (1, paths)), dW.transpose(1, 2, 0).reshape(n, -1)))
        xs = out.reshape(2 * n, paths, steps)
        swing = np.max(np.abs(xs[1]))
        assert np.all(np.isfinite(xs)) and swing < np.pi / 2, f"the pole fell: |θ| = {swing:.3g}"
        return xs[:, :, -1].T

    reference = final_states(0)
    ks = np.arange(2, 7)
    errors = np.array([np.mean(np.linalg.norm(final_states(k) - reference, axis=1)) for k in ks])
    order = np.polyfit(np.log(dt_ref * 2.0**ks), np.log(errors), 1)[0]
    report = f"dt = {dt_ref * 2.0**ks}, strong errors = {errors}, fitted order = {order:.3f}"
    assert np.all(np.diff(errors) > 0), report
    assert order >= 0.5, report
    assert order > 0.8, report  # order 1 expected: EM = Milstein for this diffusion


# --------------------------------------------------------------------------- reproducibility


def test_brownian_increments_are_seeded_and_scaled():
    """Same seed → same increments, other seed → other; N(0, dt): variance/dt within 1 %, mean
    and cross-correlation within ~4 standard errors of 0 (2e5 samples)."""
    dt = 1e-3
    a = brownian_increments(7, 100_000, 2, dt)
    assert a.shape == (100_000, 2)
    assert np.array_equal(a, brownian_increments(7, 100_000, 2, dt))
    assert not np.any(a[:100] == brownian_increments(8, 100_000, 2, dt)[:100])
    samples = a.ravel()
    assert abs(np.var(samples) / dt - 1.0) < 0.01, np.var(samples) / dt
    assert abs(np.mean(samples)) / np.sqrt(dt) < 4.0 / np.sqrt(samples.size), np.mean(samples)
    assert abs(np.corrcoef(a.T)[0, 1]) < 4.0 / np.sqrt(a.shape[0]), np.corrcoef(a.T)[0, 1]


def _run(b, seeds, x0=X0, t_end=0.5, **kwargs):
    c = b.controller
    return simulate(c.step, c.xc0, b.plant_step, x0, seeds, b.design.controller.dt, 0.0, t_end,
                    progress=False, **kwargs)


def test_simulate_same_seed_same_path(cart_pendulum):
    """Simulation is a function of the seeds: rerun → bit-identical paths; another seed →
    another path from the same start; a path does not depend on the other paths run with it."""
    b = cart_pendulum
    first = _run(b, [3, 4])
    steps = int(round(0.5 / b.design.controller.dt))
    assert first.x.shape == (2, steps + 1, 2 * b.dynamics.n)
    assert np.all(np.isfinite(first.x))
    again = _run(b, [3, 4])
    assert np.array_equal(first.x, again.x) and np.array_equal(first.tau, again.tau)
    other = _run(b, [5])
    assert np.array_equal(other.x[0, 0], first.x[0, 0])
    assert np.max(np.abs(other.x[0, 1:] - first.x[0, 1:])) > 1e-6
    assert not np.array_equal(first.x[0], first.x[1])  # the two seeds differ too
    alone = _run(b, [4])
    assert np.array_equal(alone.x[0], first.x[1])  # common random numbers, path by path


def test_simulate_equals_a_plain_loop(cart_pendulum):
    """The mapaccum/map evaluation (one 200-step chunk plus a 100-step tail, two paths with
    different starts) equals stepping the same Functions one period at a time to 1e-12:
    guards the reshaping of x, tau, signals and the chunk hand-over in ``simulate``."""
    b, c = cart_pendulum, cart_pendulum.controller
    dt, steps, seeds = b.design.controller.dt, 300, (11, 12)
    x0 = np.array([X0, [0.01, -0.03, 0.1, 0.2]])
    sim = _run(b, seeds, x0=x0, t_end=steps * dt, monitor=c.monitor,
               signal_names=c.signal_names)
    assert sim.x.shape == (2, steps + 1, 4) and sim.tau.shape == (2, steps, 1)
    assert np.allclose(sim.t, dt * np.arange(steps + 1), rtol=0, atol=1e-15)
    for p, seed in enumerate(seeds):
        dW = brownian_increments(seed, steps, 2, dt)
        xc, x = ca.DM(c.xc0), ca.DM(x0[p])
        xs, taus, sigs = [np.array(x).ravel()], [], []
        for k in range(steps):
            t = sim.t[k]
            sigs.append(np.array(c.monitor(xc, x, t)).ravel())
            xc, tau = c.step(xc, x, t)
            x = b.plant_step(x, tau, dW[k])
            xs.append(np.array(x).ravel())
            taus.append(np.array(tau).ravel())
        assert relative_error(sim.x[p], np.array(xs)) < 1e-12
        assert relative_error(sim.tau[p], np.array(taus)) < 1e-12
        assert relative_error(sim.signals[p], np.array(sigs)) < 1e-12


# --------------------------------------------------------------------------- C equals Python


def _closed_loop(xc0, step, plant, dW, dt):
    xc = xc0
    x = ca.DM(X0)
    xs, taus = [X0.copy()], []
    for k in range(dW.shape[0]):
        xc, tau = step(xc, x, k * dt)
        x = plant(x, tau, dW[k])
        xs.append(np.array(x).ravel())
        taus.append(np.array(tau).ravel())
    return np.array(xs), np.array(taus), np.array(xc).ravel()


def test_compiled_closed_loop_equals_python(cart_pendulum, compiled):
    """1000 closed-loop periods on the same dW: the compiled controller and plant reproduce the
    CasADi Functions (the simulation's source of truth) to 1e-10 relative, in x, tau and xc."""
    b, c = cart_pendulum, cart_pendulum.controller
    xc0_c = np.array(compiled["controller_init"].call([])[0]).ravel()
    assert np.array_equal(xc0_c, c.xc0)
    dt = b.design.controller.dt
    dW = brownian_increments(2024, 1000, 2, dt)
    xc0 = ca.DM(c.start_state(X0))  # the cart at rest: start from the measurement
    py = _closed_loop(xc0, c.step, b.plant_step, dW, dt)
    cc = _closed_loop(xc0, compiled["controller_step"], compiled["plant_step"], dW, dt)
    assert np.all(np.isfinite(py[0])) and np.max(np.abs(py[0][:, 1])) < 0.5  # a sane path
    errors = [relative_error(actual, expected) for actual, expected in zip(cc, py)]
    print(f"compiled C vs Python, relative differences x, tau, xc: {errors}")
    assert max(errors) < 1e-10, f"relative differences x, tau, xc: {errors}"
