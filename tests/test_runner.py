"""The compiled batch runner: the parametric plant equals the mis-modelled plant of the study,
the counter-based generator is Philox4x64-10 as numpy computes it, and the compiled closed loop
equals the CasADi one (the simulation's cross-check) path for path."""

from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest
from scipy import stats

from conftest import relative_error
from pjnn_sym import codegen, runner
from pjnn_sym.dynamics import derive, parameter_names, parametric_dynamics, plant_parameters
from pjnn_sym.plan import rig_start
from pjnn_sym.sde import (brownian_increments, parametric_plant_step, plant_step, rig_names,
                          rig_vector)
from pjnn_sym.simulate import simulate
from pjnn_sym.study import parse_mismatch, perturbed_robot

NAME = "cart_pendulum"


def _p(robot) -> np.ndarray:
    """The parametric plant's p of ``robot`` on an ideal rig (no friction, step scale 1)."""
    return np.concatenate([plant_parameters(robot), rig_vector(np.zeros(robot.n),
                                                               np.zeros(robot.n))])


def _spec(robot) -> str:
    """A mismatch of every link's mass and length (the study's language)."""
    return ",".join(f"{j}.mass=+{10 + 7 * i}%,{j}.length=-{3 + 2 * i}%"
                    for i, j in enumerate(robot.joint_names))


@pytest.mark.parametrize("name", ["cart_pendulum", "pendubot", "three_link_arm", "rail_arm",
                                  "gantry_pendulum"])
def test_parametric_plant_equals_the_mis_modelled_plant(designs, name):
    """plant_step_p at p = plant_parameters(perturbed robot) is plant_step of that robot's own
    derivation to 1e-12 relative, at 40 seeded states, efforts and increments."""
    robot = designs[name].robot
    noise = np.linspace(0.05, 0.2, robot.n)
    parametric = parametric_plant_step(parametric_dynamics(robot), 1e-3, noise)
    perturbed = perturbed_robot(robot, parse_mismatch(_spec(robot), robot))
    reference = plant_step(derive(perturbed), 1e-3, noise)
    p = np.concatenate([plant_parameters(perturbed), rig_vector(np.zeros(robot.n),
                                                                np.zeros(robot.n))])
    assert not np.allclose(p[:13 * robot.n], plant_parameters(robot))  # a real mismatch
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(40):
        x = rng.normal(0.0, 1.0, 2 * robot.n)
        tau = rng.normal(0.0, 5.0, robot.n - 1)
        dW = rng.normal(0.0, 0.03, robot.n)
        worst = max(worst, relative_error(parametric(x, tau, dW, p), reference(x, tau, dW)))
    assert worst < 1e-12, worst
    assert len(parameter_names(robot)) + len(rig_names(robot)) == p.size == 15 * robot.n + 1


def test_parameter_vector_reads_back_the_robot(designs):
    """The layout of parameter_names: the cart-pendulum's pole mass, centre of mass and inertia
    where the names say."""
    robot = designs[NAME].robot
    p = dict(zip(parameter_names(robot), plant_parameters(robot)))
    pole = robot.links[1]
    assert p["pole.mass"] == pole.mass
    assert [p[f"pole.com[{k}]"] for k in range(3)] == list(pole.com)
    assert p["pole.inertia[yy]"] == pole.inertia[1][1]
    assert p["pole.inertia[xz]"] == pole.inertia[0][2]


def test_manifest_documents_the_parameters_and_the_generated_plant_matches(builds, tmp_path):
    """The generated folder's plant_step_p, compiled, equals plant_step at the manifest's nominal
    parameters (to rounding) and the Python parametric plant at a perturbed one."""
    import json

    b = builds[NAME]
    folder = codegen.generate(b)
    path = codegen.write(folder, tmp_path / NAME)
    manifest = json.loads((path / "manifest.json").read_text())
    doc = manifest["plant_parameters"]
    robot = b.design.robot
    assert doc["names"] == list(parameter_names(robot)) + list(rig_names(robot))
    assert np.array_equal(doc["nominal"], np.concatenate([plant_parameters(robot),
                                                          rig_vector([0, 0], [0, 0])]))
    subprocess.run(["make", "-s", "-C", str(path)], check=True, capture_output=True, text=True)
    library = str(path / f"lib{NAME}.so")
    compiled = ca.external(f"{NAME}_plant_step_p", library)
    nominal = ca.external(f"{NAME}_plant_step", library)
    perturbed = np.concatenate([plant_parameters(perturbed_robot(
        b.design.robot, parse_mismatch(_spec(b.design.robot), b.design.robot))),
        rig_vector([0.5, 0.01], [1.0, 0.002])])  # with friction
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, tau, dW = rng.normal(size=4), rng.normal(size=1) * 5, rng.normal(size=2) * 0.03
        assert relative_error(compiled(x, tau, dW, doc["nominal"]), nominal(x, tau, dW)) < 1e-14
        assert relative_error(compiled(x, tau, dW, perturbed),
                              b.plant_step_p(x, tau, dW, perturbed)) < 1e-14


# --------------------------------------------------------------------------- the generator


def test_numpy_philox_is_numpys_philox():
    """runner.philox equals numpy.random.Philox (a well-kept implementation of the same
    generator) bit for bit: numpy's random_raw increments the counter, then encrypts it."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        counter = rng.integers(0, 2 ** 63, 4, dtype=np.uint64) * np.uint64(2) \
            + rng.integers(0, 2, 4, dtype=np.uint64)
        key = rng.integers(0, 2 ** 63, 2, dtype=np.uint64) * np.uint64(2)
        expected = np.random.Philox(counter=counter, key=key).random_raw(4)
        bumped = counter.copy()
        bumped[0] += np.uint64(1)
        if bumped[0] == 0:
            continue  # numpy carries into counter[1]; not a case the runner uses
        assert np.array_equal(runner.philox(bumped, key), expected)


@pytest.fixture(scope="module")
def cart_program(builds):
    b = builds[NAME]
    return runner.artefact_program(codegen.generate(b), b)


@pytest.mark.parametrize("portable", [False, True])
def test_compiled_philox_equals_numpy(cart_program, tmp_path, portable):
    """The runner's C Philox (with the 128-bit multiply, and the portable 32-bit one) gives the
    numpy bits, and its normals equal runner.normals to rounding."""
    folder = tmp_path / "c"
    folder.mkdir()
    for name, text in cart_program.sources:
        (folder / name).write_text(text)
    library = folder / "runner.so"
    flags = ["-DPJNN_PORTABLE_MULHI"] if portable else []
    subprocess.run(["gcc", *runner.CFLAGS, *flags, f"-I{folder}", "-o", str(library),
                    str(folder / "runner.c"), str(folder / f"{NAME}.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(library))
    u64 = ctypes.POINTER(ctypes.c_uint64)
    rng = np.random.default_rng(9)
    for _ in range(100):
        counter = rng.integers(0, 2 ** 63, 4, dtype=np.uint64)
        key = rng.integers(0, 2 ** 63, 2, dtype=np.uint64)
        out = np.zeros(4, dtype=np.uint64)
        lib.pjnn_philox(counter.ctypes.data_as(u64), key.ctypes.data_as(u64),
                        out.ctypes.data_as(u64))
        assert np.array_equal(out, runner.philox(counter, key))
    lib.pjnn_normals.argtypes = [ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64,
                                 ctypes.c_int, ctypes.POINTER(ctypes.c_double)]
    expected = runner.normals(77, [0, 3, 1000], 50, 6)  # 6 normals: two Philox blocks
    for a, path in enumerate((0, 3, 1000)):
        for k in range(50):
            z = np.zeros(6)
            lib.pjnn_normals(77, path, k, 6, z.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
            assert np.max(np.abs(z - expected[a, k])) < 1e-14


def test_normals_are_standard_and_independent():
    """2·10^5 normals: mean, variance, a Kolmogorov–Smirnov test, and no correlation between
    neighbouring paths, steps or joints, nor between seeds."""
    z = runner.normals(2024, np.arange(400), 250, 2)  # (paths, steps, joints)
    flat = z.ravel()
    assert abs(flat.mean()) < 5 * 1 / np.sqrt(flat.size)
    assert abs(flat.var() - 1.0) < 5 * np.sqrt(2 / flat.size)
    assert stats.kstest(flat, "norm").pvalue > 1e-3
    limit = 5 / np.sqrt(z[:, :, 0].size)
    for a, b in ((z[1:, :, 0], z[:-1, :, 0]), (z[:, 1:, 0], z[:, :-1, 0]),
                 (z[:, :, 0], z[:, :, 1]),
                 (z[:, :, 0], runner.normals(2025, np.arange(400), 250, 2)[:, :, 0])):
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < limit


def test_runner_compiles_warning_free(cart_program, tmp_path):
    """The rendered runner is C99 under -Wall -Wextra -Werror -pedantic, both multiplies."""
    for name, text in cart_program.sources:
        (tmp_path / name).write_text(text)
    for flags in ([], ["-DPJNN_PORTABLE_MULHI"]):
        result = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                                 "-pedantic", *flags, f"-I{tmp_path}", "-c",
                                 str(tmp_path / "runner.c"), "-o", str(tmp_path / "runner.o")],
                                capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
    text = dict(cart_program.sources)["runner.c"]
    assert "malloc" not in text and "static double" not in text


# --------------------------------------------------------------------------- the closed loop


def _setup(b, steps):
    dt = b.design.controller.dt
    rig = rig_start(b.plan, b.design.reference.dq0)
    t = dt * np.arange(steps + 1)
    target = b.design.reference.target.function()
    q_bd = np.array([float(target(tk)[0]) for tk in t])
    return rig, dt, t, q_bd


def test_compiled_loop_equals_casadi_on_a_mis_modelled_plant(builds, cart_program):
    """The runner around the generated C, on a mis-modelled noisy plant (p), and the CasADi
    loop on that plant's own derivation, on the same increments: trajectories to 1e-9, and the
    runner's metrics are the trajectories' (fall, RMS over the window, peaks, travel)."""
    b = builds[NAME]
    c = b.controller
    steps, paths = 3000, 6
    rig, dt, t, q_bd = _setup(b, steps)
    x0 = np.tile(rig, (paths, 1))
    x0[:, 1] = np.linspace(0.0, 0.08, paths)
    robot = perturbed_robot(b.design.robot, parse_mismatch(_spec(b.design.robot),
                                                           b.design.robot))
    noise = np.asarray(b.design.controller.noise)
    scale = 8.0
    z = runner.normals(4, np.arange(paths), steps, 2)
    increments = np.sqrt(dt) * z * scale
    truth = plant_step(derive(robot), dt, noise)
    xc0 = c.start_state(rig)
    reference = simulate(c.step, xc0, truth, x0, range(paths), dt, 0.0, steps * dt,
                         increments=increments, progress=False, engine="casadi")
    window = (500, 2500)
    block = runner.run_block(cart_program, x0, xc0, _p(robot), seed=4,
                             first_path=0, steps=steps, t0=0.0, dt=dt, q_bd=q_bd,
                             window=window, fall_angle=0.5, scale=np.full(2, scale),
                             record=True, stop_on_fall=False)
    assert relative_error(block.x, reference.x) < 1e-9
    assert relative_error(block.tau, reference.tau) < 1e-9
    q_b = reference.x[:, :, 1]
    rms = np.sqrt(np.mean((q_b - q_bd)[:, window[0]:window[1] + 1] ** 2, axis=1))
    assert np.all(block.column("fell") == 0)
    assert relative_error(block.column("rms"), rms) < 1e-9
    assert relative_error(block.column("peak_effort"), np.max(np.abs(reference.tau), axis=(1, 2))) \
        < 1e-9
    assert relative_error(block.column("peak_qb"), np.max(np.abs(q_b), axis=1)) < 1e-9
    lo, hi = block.travel()
    assert relative_error(lo, reference.x[:, :, :2].min(axis=1)) < 1e-9
    assert relative_error(hi, reference.x[:, :, :2].max(axis=1)) < 1e-9


def test_a_path_is_the_same_in_any_block_and_falls_where_its_trajectory_does(builds,
                                                                             cart_program):
    """Counter-based increments: paths 0…9 run as one block, as blocks of 3 and one at a time
    give the same bits; at 80× the design's noise some paths fall, each at the first sample with
    |q_b| ≥ 0.5 of its recorded trajectory, and stop there."""
    b = builds[NAME]
    steps = 2000
    rig, dt, t, q_bd = _setup(b, steps)
    p = _p(b.design.robot)
    xc0 = b.controller.start_state(rig)
    args = dict(steps=steps, t0=0.0, dt=dt, q_bd=q_bd, window=(200, 1800), fall_angle=0.5,
                scale=np.full(2, 80.0))
    whole = runner.run_block(cart_program, np.tile(rig, (10, 1)), xc0, p, seed=1, first_path=0,
                             **args).metrics
    parts = np.vstack([runner.run_block(cart_program, np.tile(rig, (len(r), 1)), xc0, p, seed=1,
                                        first_path=r[0], **args).metrics
                       for r in (range(0, 3), range(3, 6), range(6, 9), range(9, 10))])
    np.testing.assert_array_equal(whole, parts)
    fell = whole[:, 0] > 0
    assert 0 < fell.sum() < 10, fell  # some fall, some stand: the test sees both
    recorded = runner.run_block(cart_program, np.tile(rig, (10, 1)), xc0, p, seed=1,
                                first_path=0, record=True, stop_on_fall=False, **args)
    for i in np.nonzero(fell)[0]:
        k = np.argmax(np.abs(recorded.x[i, :, 1]) >= 0.5)
        assert whole[i, 1] == t[k] and whole[i, 5] == k and np.isnan(whole[i, 2])
    other = runner.run_block(cart_program, np.tile(rig, (10, 1)), xc0, p, seed=2, first_path=0,
                             **args).metrics
    assert not np.array_equal(other[:, 2:5], whole[:, 2:5])  # another seed, other paths


def test_simulate_engines_agree_with_sensing_monitor_and_snapshots(builds):
    """simulate's compiled engine (the default) and its CasADi engine give the same Paths for the
    controller behind the design's encoders and filter, with its monitor and snapshots."""
    from pjnn_sym.sensing import sensed

    b = builds[NAME]
    c = b.controller
    rig, dt, _, _ = _setup(b, 1)
    step, xc0, monitor = sensed(b.estimator.sensing, c.step, c.start_state(rig), dt, c.monitor)
    x0 = np.tile(rig, (4, 1))
    x0[:, 1] = 0.05
    runs = [simulate(step, xc0, b.plant_step, x0, range(4), dt, 0.0, 1.5, monitor=monitor,
                     signal_names=c.signal_names, progress=False, snapshot_every=500,
                     engine=engine) for engine in ("compiled", "casadi")]
    for field in ("x", "tau", "signals", "snapshots", "snapshot_t"):
        assert relative_error(getattr(runs[0], field), getattr(runs[1], field)) < 1e-12, field
    assert runs[0].snapshots.shape == (4, 4, step.size1_in(0))
    assert np.array_equal(runs[0].x[0, 1:11], runs[1].x[0, 1:11])


def test_brownian_increments_path_is_unchanged(builds):
    """simulate's seeds still mean numpy PCG64 increments (the study's noise paths)."""
    b = builds[NAME]
    rig, dt, _, _ = _setup(b, 1)
    c = b.controller
    paths = simulate(c.step, c.start_state(rig), b.plant_step, rig, [3], dt, 0.0, 0.01,
                     progress=False)
    manual = simulate(c.step, c.start_state(rig), b.plant_step, rig, [3], dt, 0.0, 0.01,
                      progress=False, increments=brownian_increments(3, 10, 2, dt)[None],
                      engine="casadi")
    assert relative_error(paths.x, manual.x) < 1e-14


def test_measurement_stage_is_what_ctrl_step_q_runs(builds):
    """Behind the cart's encoders, one period of delay and the generated estimator, the runner's
    trajectories are a Python loop of the same steps (quantise, delay, estimator_step,
    controller_step, plant_step_p), bit for bit."""
    b = builds[NAME]
    res = np.array(b.estimator.sensing.resolution)
    measurement = runner.Measurement(tuple(res), 1, True)
    prog = runner.artefact_program(codegen.generate(b), b, measurement)
    steps = 600
    rig, dt, _, _ = _setup(b, steps)
    p = _p(b.design.robot)
    xc0 = b.controller.start_state(rig)
    scale = np.full(2, 5.0)
    block = runner.run_block(prog, np.tile(rig, (2, 1)), xc0, p, seed=3, first_path=0,
                             steps=steps, t0=0.0, dt=dt, q_bd=np.zeros(steps + 1),
                             window=(0, steps), fall_angle=0.5, scale=scale, record=True,
                             stop_on_fall=False)
    lib = runner.load(prog)  # the runner's own normals (numpy's libm may round differently)
    z = np.zeros((2, steps, 2))
    for i in range(2):
        for k in range(steps):
            lib.pjnn_normals(3, i, k, 2, z[i, k].ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    estimator, step = b.estimator.step, b.controller.step
    for i in range(2):
        x, xc = rig.copy(), ca.DM(xc0)
        e = ca.DM.zeros(estimator.size1_in(0))
        xs, ring = [x.copy()], []
        for k in range(steps):
            seen = x.copy()
            seen[:2] = res * np.round(x[:2] / res)
            ring = [seen.copy(), seen.copy()] if k == 0 else ring
            ring[k % 2] = seen
            e, x_hat = estimator(e, ring[(k + 1) % 2][:2])  # the sample of the period before
            xc, tau = step(xc, x_hat, k * dt)
            x = np.array(b.plant_step_p(x, tau, np.sqrt(dt) * z[i, k] * scale, p)).ravel()
            xs.append(x)
        np.testing.assert_array_equal(block.x[i], np.array(xs))


def test_the_rig_is_a_python_loop_of_lag_friction_delay_and_jitter(builds):
    """Behind the encoders, two periods of delay, a 30 ms actuator lag, cart friction and 10 %
    sample-time jitter, the runner's trajectories are a Python loop of the same steps, bit for
    bit: the lag filter τ_act += α (τ - τ_act) from 0, the plant's friction and step scale in
    its parameters, the jittered step from the path's own Philox counter (step, path,
    JITTER_BLOCK)."""
    b = builds[NAME]
    res = np.array(b.estimator.sensing.resolution)
    prog = runner.artefact_program(codegen.generate(b), b,
                                   runner.Measurement(tuple(res), 1, True))
    steps, delay, lag, jitter, seed = 500, 2, 0.03, 0.1, 7
    rig, dt, _, _ = _setup(b, steps)
    p = np.concatenate([plant_parameters(b.design.robot), rig_vector([1.0, 0.0], [1.0, 0.0])])
    xc0 = b.controller.start_state(rig)
    scale = np.full(2, 3.0)
    block = runner.run_block(prog, np.tile(rig, (2, 1)), xc0, p, seed=seed, first_path=0,
                             steps=steps, t0=0.0, dt=dt, q_bd=np.zeros(steps + 1),
                             window=(0, steps), fall_angle=0.5, scale=scale, record=True,
                             stop_on_fall=False, lag=[lag], delay=delay, jitter=jitter)
    lib = runner.load(prog)
    alpha = -np.expm1(-dt / lag)
    estimator, step = b.estimator.step, b.controller.step
    for i in range(2):
        x, xc, tau_act = rig.copy(), ca.DM(xc0), 0.0
        e = ca.DM.zeros(estimator.size1_in(0))
        xs, ring = [x.copy()], []
        for k in range(steps):
            seen = x.copy()
            seen[:2] = res * np.round(x[:2] / res)
            ring = [seen.copy()] * (delay + 1) if k == 0 else ring
            ring[k % (delay + 1)] = seen
            e, x_hat = estimator(e, ring[(k + 1) % (delay + 1)][:2])
            xc, tau = step(xc, x_hat, k * dt)
            tau_act = tau_act + alpha * (float(tau) - tau_act)
            r = runner.philox([k, i, 0x6A6974746572, 0], [seed, runner.STREAM])
            s = 1.0 + jitter * (2.0 * (float(r[0] >> np.uint64(11)) / 9007199254740992.0) - 1.0)
            z = np.zeros(2)
            lib.pjnn_normals(seed, i, k, 2, z.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
            p[-1] = s
            x = np.array(b.plant_step_p(x, [tau_act], np.sqrt(dt * s) * z * scale, p)).ravel()
            xs.append(x)
        np.testing.assert_array_equal(block.x[i], np.array(xs))
    assert np.max(np.abs(block.tau)) > 0.1  # the loop did work


def test_friction_and_step_scale_of_the_parametric_plant(builds):
    """Closed forms of one step: friction changes the velocities by -h M⁻¹ (b q̇ + τ_c
    tanh(q̇ / v_s)); a step scale s makes the step s dt long (positions move by s dt q̇)."""
    from pjnn_sym.sde import FRICTION_SPEED

    b = builds[NAME]
    robot = b.design.robot
    base = plant_parameters(robot)
    M = b.dynamics.function("M")
    rng = np.random.default_rng(9)
    for _ in range(10):
        x = rng.normal(0, [0.5, 0.1, 1.0, 0.5])
        tau, dW = rng.normal(size=1), np.zeros(2)
        visc, coul = np.array([1.3, 0.02]), np.array([0.8, 0.01])
        free = np.array(b.plant_step_p(x, tau, dW, np.concatenate([base, rig_vector([0, 0], [0, 0])]))).ravel()
        rubbing = np.array(b.plant_step_p(x, tau, dW, np.concatenate([base, rig_vector(visc, coul)]))).ravel()
        force = visc * x[2:] + coul * np.tanh(x[2:] / FRICTION_SPEED)
        expected = -1e-3 * np.linalg.solve(np.array(M(x[:2])), force)
        np.testing.assert_allclose(rubbing[2:] - free[2:], expected, rtol=1e-9, atol=1e-15)
        long = np.array(b.plant_step_p(x, tau, dW, np.concatenate([base, rig_vector([0, 0], [0, 0], 2.0)]))).ravel()
        np.testing.assert_allclose(long[:2] - x[:2], 2e-3 * x[2:], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("flags", ["portable", "O2 only", "O3"])
def test_the_host_flags_change_no_value(builds, monkeypatch, tmp_path, flags):
    """The runner as this machine compiles it (``compile_flags()``: CFLAGS plus ``-mavx`` on an
    x86-64 CPU with AVX) gives the trajectories, efforts and metrics of the portable build
    (CFLAGS alone), of the earlier ``-std=c99 -O2 -ffp-contract=off`` and of ``-O3``, bit for
    bit, behind the rig (encoders, estimator, two periods of delay, lag, friction, jitter)."""
    import dataclasses

    b = builds[NAME]
    res = np.array(b.estimator.sensing.resolution)
    prog = runner.artefact_program(codegen.generate(b), b,
                                   runner.Measurement(tuple(res), 1, True))
    steps = 400
    rig, dt, _, _ = _setup(b, steps)
    p = np.concatenate([plant_parameters(b.design.robot), rig_vector([1.0, 0.0], [1.0, 0.0])])
    xc0 = b.controller.start_state(rig)

    def run(program):
        return runner.run_block(program, np.tile(rig, (3, 1)), xc0, p, seed=11, first_path=0,
                                steps=steps, t0=0.0, dt=dt, q_bd=np.zeros(steps + 1),
                                window=(0, steps), fall_angle=0.5, scale=np.full(2, 4.0),
                                record=True, stop_on_fall=False, lag=[0.02], delay=2,
                                jitter=0.1)

    here = run(prog)
    monkeypatch.setenv("PJNN_SYM_CACHE", str(tmp_path))
    if flags == "portable":
        if not runner.host_flags():
            pytest.skip("this CPU takes no host flags: its build is the portable one")
        other = dataclasses.replace(prog, portable=True)
    else:
        other = prog
        chosen = {"O2 only": ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off"),
                  "O3": runner.CFLAGS + ("-O3",)}[flags]
        monkeypatch.setattr(runner, "compile_flags", lambda portable=False: chosen)
    there = run(other)
    assert list(tmp_path.glob("runner/*.so"))  # compiled afresh with the other flags
    for field in ("x", "tau", "metrics"):
        np.testing.assert_array_equal(getattr(here, field), getattr(there, field))
    assert np.max(np.abs(here.tau)) > 0.1


@pytest.mark.parametrize("name", ["pendubot", "three_link_arm"])
def test_the_host_flags_change_no_value_on_other_robots(builds, monkeypatch, tmp_path, name):
    """As above on robots with more revolute joints (more of libm's sin and cos, other
    generated code): this machine's build and the portable one give the same trajectories,
    efforts and metrics bit for bit, behind a 20 ms lag on every actuated joint."""
    import dataclasses

    if not runner.host_flags():
        pytest.skip("this CPU takes no host flags: its build is the portable one")
    b = builds[name]
    prog = runner.artefact_program(codegen.generate(b), b)
    steps = 300
    rig, dt, _, q_bd = _setup(b, steps)
    p = _p(b.design.robot)
    xc0 = b.controller.start_state(rig)
    n_a = b.design.robot.n - 1

    def run(program):
        return runner.run_block(program, np.tile(rig, (2, 1)), xc0, p, seed=13, first_path=0,
                                steps=steps, t0=0.0, dt=dt, q_bd=q_bd, window=(0, steps),
                                fall_angle=1.0, scale=np.full(b.design.robot.n, 3.0),
                                record=True, stop_on_fall=False, lag=[0.02] * n_a)

    here = run(prog)
    monkeypatch.setenv("PJNN_SYM_CACHE", str(tmp_path))
    there = run(dataclasses.replace(prog, portable=True))
    assert list(tmp_path.glob("runner/*.so"))
    for field in ("x", "tau", "metrics"):
        np.testing.assert_array_equal(getattr(here, field), getattr(there, field))
    assert np.max(np.abs(here.tau)) > 0.01
