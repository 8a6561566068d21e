"""Stage 'certify': the generated controller, compiled, over the design's envelope; designs that
fail write nothing deployable (or, when asked, a folder whose API refuses to build unaccepted)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import DESIGNS, ROOT, design_path
from pjnn_sym import codegen
from pjnn_sym.campaign import clopper_pearson_upper
from pjnn_sym.certify import certificate_key, certify
from pjnn_sym.workflow import load_design, run_design
from pjnn_sym.design import make_design
from pjnn_sym.errors import CertificationError, ModelError, ValidationError
from pjnn_sym.requirements import corners, make_envelope, make_requirements, paths_for

NAME = "cart_pendulum"
# the shipped cart's envelope options (designs/cart_pendulum.py)
SHIPPED = dict(seed=1, lag=[0.02], coulomb=[1.0, 0.0], viscous=[1.0, 0.0], delay=2)


@pytest.fixture(scope="module")
def cart_design():
    return load_design(design_path(NAME))


def _variant(design, requirements=None, envelope=None):
    return dataclasses.replace(
        design, requirements=make_requirements(design.robot, requirements)
        if requirements is not None else design.requirements,
        envelope=make_envelope(design.robot, envelope) if envelope is not None
        else design.envelope)


def test_paths_for_is_the_smallest_sufficient_count():
    """With no failure in paths_for(p) paths the Clopper–Pearson 95 % bound is at most p, and
    with one path fewer it is not (the closed form 1 - 0.05^(1/n))."""
    for p in (0.1, 0.01, 1e-3):
        n = paths_for(p)
        assert clopper_pearson_upper(0, n) <= p < clopper_pearson_upper(0, n - 1)
        assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)
    assert paths_for(0.01) == 299 and paths_for(1e-3) == 2995


def test_requirements_and_envelope_are_validated(cart_design):
    robot = cart_design.robot
    bad = [(dict(fall=1.5), "requirements.fall"), (dict(rms=-1.0), "requirements.rms"),
           (dict(effort=[1.0, 2.0]), "requirements.effort"),
           (dict(window=(5.0, 2.0)), "requirements.window"),
           (dict(travel="yes"), "requirements.travel"), (dict(speed=1), "requirements"),
           (dict(long_horizon=20.0), "requirements.long_horizon"),
           (dict(horizon=30.0, long_horizon=25.0), "requirements.long_horizon"),
           (dict(long_horizon=7200.0), "requirements.long_horizon"),
           (dict(long_paths=True), "requirements.long_paths"),
           (dict(long_paths=-1), "requirements.long_paths")]
    for options, field in bad:
        with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
            make_requirements(robot, options)
    # the long run's default follows a long horizon, and is none where it cannot be longer
    assert make_requirements(robot, dict(horizon=150.0)).long_horizon == 300.0
    assert make_requirements(robot, dict(horizon=3600.0)).long_paths == 0
    assert make_requirements(robot, dict(horizon=150.0, long_horizon=60.0,
                                         long_paths=0)).long_paths == 0
    assert make_requirements(robot, {}).long_horizon == 120.0
    bad = [(dict(mismatch=["cart.mas=+3%"]), "--mismatch"), (dict(mismatch="nominal"),
                                                             "envelope.mismatch"),
           (dict(noise_scale=[-1.0]), "envelope.noise_scale"), (dict(delay=-1), "envelope.delay"),
           (dict(paths=0), "envelope.paths"), (dict(seed=1.5), "envelope.seed")]
    for options, field in bad:
        with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
            make_envelope(robot, options)
    with pytest.raises(ValidationError, match="requirements: needs the controller"):
        make_design("bare", robot, requirements=dict(fall=0.01))
    sys.path.insert(0, str(ROOT / "designs"))
    import cart_pendulum as script

    with pytest.raises(ValidationError, match=r"envelope\.paths: 12 paths per point cannot "
                       r"bound .* at least 299"):
        make_design("cart_pendulum", robot, lqr=script.LQR, plan=script.PLAN,
                    controller=script.CONTROLLER, envelope=dict(paths=12))


def test_effort_requirement_above_the_actuator_limit_is_refused():
    sys.path.insert(0, str(ROOT / "designs"))
    import cart_pendulum as script

    with pytest.raises(ValidationError, match="requirements.effort"):
        make_design("cart_pendulum", script.cart_pendulum_robot(), lqr=script.LQR,
                    plan=script.PLAN, controller=script.CONTROLLER, limits=script.LIMITS,
                    requirements=dict(effort=[25.0]))


def test_default_envelope_is_the_box_over_links(cart_design):
    """The nominal robot, the 8 corners of cart mass, pole mass and pole length, 4 interior
    points; the shipped cart's rig: two periods of delay."""
    env = cart_design.envelope
    assert env.mismatch == corners(cart_design.robot)[0] and len(env.mismatch) == 13
    assert env.mismatch[1] == "cart.mass=+10%,pole.mass=+10%,pole.length=+5%"
    assert env.noise_scale == (1.0, 2.0) and env.delay == 2 and env.sensing


@pytest.fixture(scope="module")
def cart_certificate(builds):
    b = builds[NAME]
    folder = codegen.generate(b)
    return b, folder, certify(b, folder)


@pytest.mark.slow
def test_the_shipped_cart_certificate_is_reproduced(cart_certificate):
    """The certificate recomputed now (7774 paths of the compiled C, behind the encoders, the
    estimator, two periods of delay, 20 ms of actuator lag and cart friction; its margins
    too) is the committed manifest's, figure for figure."""
    b, folder, cert = cart_certificate
    committed = json.loads((ROOT / "generated" / NAME / "manifest.json").read_text())
    assert cert.passed and cert.failures == ()
    assert cert.as_dict() == committed["certificate"]
    record = cert.as_dict()
    assert record["paths"] == 26 * 299 and len(record["points"]) == 26
    assert record["artefact"]["sha256"] == hashlib.sha256(folder.files[f"{NAME}.c"]).hexdigest()
    assert record["artefact"]["functions"][0] == f"{NAME}_estimator_step"
    assert record["measurement"]["delay_periods"] == 2
    for point in record["points"]:
        assert max(point["fell"], point["left_limits"]) <= point["failed"] \
            <= point["fell"] + point["left_limits"]
        assert point["fail_bound"] == pytest.approx(clopper_pearson_upper(point["failed"], 299),
                                                    rel=1e-3)
        assert point["travel"][0][0] >= -1.5 and point["travel"][0][1] <= 1.5


@pytest.mark.parametrize("name", DESIGNS)
def test_committed_certificates_hold_for_the_designs_as_they_are(builds, name):
    """Every shipped folder with a controller carries a certificate whose key is that of the
    design and its generated C now; the one that did not pass (the paper's own laws) is marked
    in its API header, which refuses to build unaccepted."""
    b = builds[name]
    manifest = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
    if b.control is None:
        assert "certificate" not in manifest
        return
    cert = manifest["certificate"]
    assert cert["key"] == certificate_key(b, codegen.generate(b))
    header = (ROOT / "generated" / name / f"{name}_api.h").read_text()
    guard = f"#ifndef {name.upper()}_ACCEPT_UNCERTIFIED"
    assert (guard in header) == (not cert["passed"])
    assert cert["passed"] == (name != "cart_pendulum_paper")


@pytest.mark.slow
def test_an_effort_requirement_no_controller_meets_writes_nothing(cart_design, tmp_path):
    """The cart's controller needs more than 2 N: refused, naming the requirement, the joint,
    the measured peak and the point; no folder."""
    design = _variant(cart_design, dict(effort=[2.0], fall=0.25),
                      dict(mismatch=["nominal"], noise_scale=[1.0], paths=12))
    out = tmp_path / "refused"
    with pytest.raises(CertificationError, match=r"requirement effort: joint 'cart' peaks at "
                       r"[\d.]+, more than 2, at plant 'nominal', noise ×1"):
        run_design(design, out, quiet=True, closed_loop=False)
    assert not out.exists()


def test_a_poor_fit_is_refused_before_the_closed_loop(cart_design, builds, tmp_path):
    b = builds[NAME]
    variant = dataclasses.replace(b, design=_variant(cart_design, dict(fit=1e-6)))
    cert = certify(variant)
    assert not cert.passed and cert.as_dict()["paths"] == 0
    assert "requirement fit: the HONN fit of the ideal gains has a held-out relative RMS of" \
        in cert.failures[0]
    out = tmp_path / "fit"
    with pytest.raises(CertificationError, match="requirement fit"):
        run_design(_variant(cart_design, dict(fit=1e-6)), out, quiet=True, closed_loop=False)
    assert not out.exists()


def test_a_plan_that_leaves_its_limits_writes_nothing(tmp_path):
    sys.path.insert(0, str(ROOT / "designs"))
    import cart_pendulum as script

    design = make_design("short_rail", script.cart_pendulum_robot(), lqr=script.LQR,
                         plan=script.PLAN, controller=script.CONTROLLER,
                         limits=dict(effort=[20.0], position=[(-0.5, 0.5), None]))
    out = tmp_path / "short_rail"
    with pytest.raises(ModelError, match="joint 'cart' leaves its limits.position"):
        run_design(design, out, quiet=True)
    assert not out.exists()


def test_allow_uncertified_writes_an_api_that_refuses_to_build_unaccepted(cart_design,
                                                                          tmp_path):
    design = _variant(cart_design, dict(effort=[2.0], fall=0.25),
                      dict(mismatch=["nominal"], noise_scale=[1.0], paths=12))
    out = run_design(design, tmp_path / "marked", quiet=True, closed_loop=False,
                     allow_uncertified=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["certificate"]["passed"] is False
    assert manifest["certificate"]["failures"] == [
        f for f in manifest["certificate"]["failures"] if f.startswith("requirement effort")]
    assert "## Certificate\n\n**FAILED**" in (out / "report.md").read_text()
    compile_api = ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c",
                   str(out / f"{NAME}_api.c"), f"-I{out}", "-o", str(tmp_path / "api.o")]
    refused = subprocess.run(compile_api, capture_output=True, text=True)
    assert refused.returncode != 0 and "uncertified controller" in refused.stderr
    accepted = subprocess.run(compile_api + ["-DCART_PENDULUM_ACCEPT_UNCERTIFIED"],
                              capture_output=True, text=True)
    assert accepted.returncode == 0, accepted.stderr


@pytest.mark.slow
def test_cli_names_the_failed_requirement_and_exits_2(tmp_path):
    script = tmp_path / "strict_cart.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT / 'designs')!r})\n"
        "import cart_pendulum as c\n"
        "from pjnn_sym import make_design\n"
        "def design():\n"
        "    return make_design('cart_pendulum', c.cart_pendulum_robot(), lqr=c.LQR, "
        "plan=c.PLAN, controller=c.CONTROLLER, limits=c.LIMITS, sensing=c.SENSING,\n"
        "                       requirements=dict(effort=[2.0], fall=0.3),\n"
        "                       envelope=dict(mismatch=['nominal'], noise_scale=[1.0], "
        "paths=10))\n")
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "generate", str(script),
                             "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert "requirement effort: joint 'cart'" in result.stderr and "Traceback" not in result.stderr
    assert "--allow-uncertified" in result.stderr
    assert not out.exists()


def test_the_figures_do_not_depend_on_the_engine(builds, cart_design):
    """Threads (the default), this thread and a LocalCluster give the same certificate."""
    b = builds[NAME]
    small = dataclasses.replace(b, design=_variant(
        cart_design, dict(fall=0.2), dict(mismatch=["nominal", MISMATCH_CORNER],
                                           noise_scale=[1.0, 3.0], paths=14)))
    records = [certify(small, engine=engine, workers=2).as_dict()
               for engine in ("threads", "serial", "local")]
    assert records[0] == records[1] == records[2]
    assert records[0]["paths"] == 4 * 14


def test_the_long_run_continues_the_certificates_paths(builds, cart_design):
    """The long run: ``long_paths`` paths per point of ``long_horizon`` s, their RMS over the last
    minute (here the window's end to 30 s), the window's median beside it; a requirement it
    misses is named as the long run's."""
    b = builds[NAME]
    small = dataclasses.replace(b, design=_variant(
        cart_design, dict(fall=0.2, long_horizon=30.0, long_paths=3),
        dict(mismatch=["nominal"], noise_scale=[1.0], paths=14)))
    record = certify(small, workers=2).as_dict()
    run = record["long_run"]
    assert run["paths"] == 3 and run["horizon"] == 30.0 and run["window"] == [18.0, 30.0]
    assert run["failed"] == 0 and len(run["points"]) == 1
    point = run["points"][0]
    assert 1e-3 < point["rms_p50"] <= point["rms_max"] == run["rms_max"] < 2e-2
    # the long paths are the certificate's first three, continued: run apart for 20 and for 30
    # s, the same paths agree over the first 20 s, and their window's median is the record's
    from pjnn_sym import codegen, runner
    from pjnn_sym.campaign import CampaignSpec, setup
    from pjnn_sym.certify import measurement_of
    env = small.design.envelope
    prog = runner.artefact_program(codegen.generate(small), small, measurement_of(small))
    traces = []
    for t_end in (20.0, 30.0):
        spec = CampaignSpec(paths=3, mismatch=env.mismatch, noise_scale=env.noise_scale,
                            seed=env.seed, t_end=t_end, window=(5.0, 18.0),
                            fall_angle=0.5, start=env.start, rig=env.rig)
        s_ = setup(small, spec)
        block = runner.run_block(prog, np.tile(s_.x0, (3, 1)), s_.xc0,
                                 s_.parameters[next(iter(s_.parameters))], seed=s_.seed,
                                 first_path=0, steps=s_.steps, t0=s_.t0, dt=s_.dt, q_bd=s_.q_bd,
                                 window=s_.window, fall_angle=s_.fall_angle,
                                 scale=np.ones(2), delay=s_.delay, record=True)
        traces.append(block)
    steps = traces[0].x.shape[1]
    np.testing.assert_array_equal(traces[0].x, traces[1].x[:, :steps])
    assert point["rms_p50_window"] == pytest.approx(
        float(np.median(traces[0].metrics[:, 2])), rel=1e-3)
    assert run["last_minute_over_window"] == pytest.approx(
        point["rms_p50"] / point["rms_p50_window"], rel=1e-3)
    tight = dataclasses.replace(b, design=_variant(
        cart_design, dict(fall=0.2, rms=1e-3, long_horizon=30.0, long_paths=3),
        dict(mismatch=["nominal"], noise_scale=[1.0], paths=59)))
    failures = certify(tight, workers=2).failures
    assert any(f.startswith("requirement long run rms: ") and "[18.0, 30.0] s" in f
               for f in failures), failures
    off = dataclasses.replace(b, design=_variant(
        cart_design, dict(fall=0.2, long_paths=0),
        dict(mismatch=["nominal"], noise_scale=[1.0], paths=14)))
    assert certify(off, workers=2).as_dict()["long_run"]["paths"] == 0


MISMATCH_CORNER = "cart.mass=-10%,pole.mass=-10%,cart.length=-5%,pole.length=-5%"


def test_an_arm_whose_fit_is_poor_writes_nothing(tmp_path):
    """The three-link arm with a first-order HONN: its network cannot represent the ideal gains
    (held-out relative RMS ≈ 1), and the design is refused before any path runs."""
    sys.path.insert(0, str(ROOT / "designs"))
    import three_link_arm as arm

    design = make_design("three_link_arm", arm.three_link_robot(), lqr=arm.LQR, plan=arm.PLAN,
                         controller=dict(arm.CONTROLLER, order=1, order_v=1), limits=arm.LIMITS)
    out = tmp_path / "poor_fit"
    with pytest.raises(CertificationError, match=r"requirement fit: the HONN fit of the ideal "
                       r"gains has a held-out relative RMS of 0\.9\d*, more than 0\.1"):
        run_design(design, out, quiet=True)
    assert not out.exists()


def test_the_key_changes_with_what_the_figures_depend_on(builds, cart_design):
    """A coarser encoder, another delay, seed or noise gives another key (so a stale
    certificate is never reused); the description does not."""
    b = builds[NAME]
    folder = codegen.generate(b)
    key = certificate_key(b, folder)
    coarse = dataclasses.replace(b, control=dataclasses.replace(b.control, estimator=(
        dataclasses.replace(b.estimator, sensing=dataclasses.replace(
            b.estimator.sensing, resolution=(1e-3, 0.01))))))
    assert certificate_key(coarse, folder) != key
    assert cart_design.envelope.seed == 1
    rebuilt = dataclasses.replace(b, design=_variant(cart_design, envelope=SHIPPED))
    assert certificate_key(rebuilt, folder) == key  # the same envelope, made again
    for envelope in (dict(delay=3), dict(seed=7), dict(noise_scale=[1.0, 3.0]), dict(lag=[0.03]),
                     dict(coulomb=[0.5, 0.0]), dict(viscous=[2.0, 0.0]), dict(jitter=0.1),
                     dict(interior=3)):
        other = dataclasses.replace(b, design=_variant(cart_design,
                                                       envelope=dict(SHIPPED, **envelope)))
        assert certificate_key(other, folder) != key, envelope
    same = dataclasses.replace(b, design=dataclasses.replace(b.design, description="renamed"))
    assert certificate_key(same, folder) == key
