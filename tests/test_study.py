"""The tracking study: the closed-loop targets of the shipped cart-pendulum design on a reduced
Monte Carlo run, the plant mis-modelling, and `pjnn-sym simulate`."""

from __future__ import annotations

import dataclasses

import hashlib
import re
import runpy
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, design_path, relative_error, with_certificate
from pjnn_sym import ValidationError
from pjnn_sym.cli import main
from pjnn_sym.dynamics import derive
from pjnn_sym.report import STUDY_MARKER
from pjnn_sym.sampling import sample_states
from pjnn_sym.learning import learning_error
from pjnn_sym.partition import partition
from pjnn_sym.plan import rig_start
from pjnn_sym.controller import design_controller
from pjnn_sym.study import ABLATIONS, Scenario, parse_mismatch, perturbed_robot, run_study

MISMATCH = "cart.mass=+20%,pole.mass=+15%,pole.length=-5%"


@pytest.fixture(scope="module")
def cart(builds):
    return builds["cart_pendulum"]


@pytest.fixture(scope="module")
def reduced_study(cart):
    """3 seeds × 2 pole starts, 12 s (the full study: 20 seeds, 20 s, in README/report.md)."""
    scenario = Scenario(mismatch=parse_mismatch(MISMATCH, cart.design.robot), seeds=3,
                        starts=(0.0, 0.05), t_end=12.0, window=(5.0, 12.0),
                        controllers=("honn", "model", "lqr"))
    return run_study(cart, scenario, progress=False)


def test_reduced_tracking_run_meets_the_targets(reduced_study):
    """The study's targets: pole RMS over the window <= 1e-2 rad (mean over seeds), no path with
    |θ| >= 0.5 rad, |F| < 100 N. Started at rest on the rail, this 12 s run measured 3.9e-3 rad
    (the outer loop's launch reaches into its window [5, 12] s); the tighter 6e-3 bound catches a
    regression long before the target is lost."""
    s = reduced_study.metrics["honn"].summary()
    assert s["paths"] == 6 and s["fell"] == 0
    assert s["rms_mean"] <= 1e-2 and s["rms_mean"] <= 6e-3, s
    assert s["peak_angle"] < 0.5 and s["peak_force"] < 100.0, s


def test_peers_run_on_the_same_plant_and_noise(reduced_study):
    """The ideal model-based controller and the LQR track too (measured ~2e-3 rad); every
    controller saw the same increments, so their first plant states coincide."""
    for key in ("model", "lqr"):
        s = reduced_study.metrics[key].summary()
        assert s["fell"] == 0 and s["rms_mean"] < 5e-3, (key, s)
    x = {k: p.x[:, 0] for k, p in reduced_study.paths.items()}
    assert np.array_equal(x["honn"], x["model"]) and np.array_equal(x["honn"], x["lqr"])
    assert reduced_study.metrics["lqr"].settling is None  # no matching error for the LQR


def test_matching_error_plateaus_just_above_the_band(cart, reduced_study):
    """The mismatch pushes e above the band and it stays on a plateau just above it (measured
    2.96e-3-3.25e-3 against 2.5e-3), with the shipped deviation regressors and with the paper's:
    on its rail the cart's position stays small, so the two regressors give plateaus within 10 %
    of each other (before the rail, with the cart 20-40 m away, the paper's re-entered the band
    in ~4 s). The cubic part of (37) is negligible against the k_2 term (the report's reading of
    Lemma 1)."""
    config = dataclasses.replace(cart.design.controller, regressors="state")
    paper = dataclasses.replace(cart, design=dataclasses.replace(cart.design, controller=config),
                                control=dataclasses.replace(
                                    cart.control, controller=design_controller(
                                        cart.design, cart.mechanics, cart.reference, config)))
    scenario = dataclasses.replace(reduced_study.scenario, controllers=("honn",))
    m = run_study(paper, scenario, progress=False).metrics["honn"]
    band = scenario.band
    shipped = reduced_study.metrics["honn"]
    for metrics in (m, shipped):
        assert np.all(metrics.peak_e > band)  # there was something to settle
        assert np.all((metrics.plateau > band) & (metrics.plateau < 2 * band)), metrics.plateau
    assert np.all(np.abs(m.plateau / shipped.plateau - 1.0) < 0.1)
    lemma = reduced_study.lemma1
    assert lemma["peak"] == pytest.approx(np.max(shipped.peak_e))
    assert 0 < lemma["bound"] < 0.1  # the bound (s) is far below any measured settling
    assert lemma["cubic_peak"] < 1e-3 * lemma["linear_peak"]


def test_zero_initial_weights_with_the_shipped_laws_fall(cart):
    """From zero weights the shipped laws, tuned for a lagging actuator (Γ = 1e4, Γ_v = 1e2),
    cannot learn the gains before the pole falls: every path falls (the full study: 40 of 40,
    the first at 0.54 s), while the offline-fitted weights the design ships stand on the same
    paths. (At Γ = 1e6 the pole stayed up at 6.8e-2 rad; the paper's own laws from zero weights
    are cart_pendulum_paper.)"""
    scenario = Scenario(seeds=2, starts=(0.05,), t_end=12.0, window=(5.0, 12.0),
                        controllers=("honn", "honn_zero"))  # after the launch from rest
    metrics = run_study(cart, scenario, progress=False).metrics
    zero, fitted = metrics["honn_zero"].summary(), metrics["honn"].summary()
    assert zero["fell"] == zero["paths"] == 2 and fitted["fell"] == 0, (zero, fitted)
    assert fitted["rms_mean"] < 1e-2


def test_mismatch_scales_mass_and_length_like_a_rod(cart):
    factory = runpy.run_path(str(design_path("cart_pendulum")))["cart_pendulum_robot"]
    robot = perturbed_robot(cart.design.robot, parse_mismatch(MISMATCH, cart.design.robot))
    expected = factory(2.4 * 1.2, 0.23 * 1.15, 0.18 * 0.95)
    mine, theirs = derive(robot), derive(expected)
    qs, dqs = sample_states(robot, 20, seed=3)
    for q, dq in zip(qs, dqs):
        for label in ("M", "g"):
            a = np.array(mine.function(label)(q))
            b = np.array(theirs.function(label)(q))
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))


def test_study_runs_past_the_lqr_horizon_and_refuses_more_than_an_hour(cart):
    """The controllers continue past the switch time (pjnn_sym.continuation): 40 s of the study,
    twice the LQR table's usable range, stands for the HONN controller and the LQR peer, both
    started bumplessly from the rig at rest, and tracks in its last 15 s as in [5, 20] s. A
    horizon is a cost limit only: beyond an hour per path it is refused."""
    study = run_study(cart, Scenario(seeds=1, starts=(0.0,), t_end=40.0, window=(5.0, 40.0),
                                     controllers=("honn", "lqr")), progress=False)
    for key in ("honn", "lqr"):
        paths = study.paths[key]
        t, q_b = paths.t, paths.x[0, :, 1]
        error = q_b - np.pi / 30 * np.sin(t)
        early = np.sqrt(np.mean(error[(t >= 5) & (t < 20)] ** 2))
        late = np.sqrt(np.mean(error[t >= 25] ** 2))
        assert np.all(np.isfinite(q_b)) and np.max(np.abs(q_b)) < 0.3, key
        assert late < 1.5 * early + 1e-3, (key, early, late)
    with pytest.raises(ValidationError, match=r"--t-end: 4000\.0 s; expected a horizon t_end in "
                                              r"\(0, 3600\] s"):
        run_study(cart, Scenario(seeds=1, starts=(0.0,), t_end=4000.0), progress=False)


def test_lqr_peer_starts_bumplessly(cart):
    """The LQR peer's reference offset starts at the rig's departure from the plan (the cart at
    rest, the plan at -1.014 m/s): its first force is what the pole's lean alone asks, not the
    kick of a 1 m/s velocity error (the LQR peer without the offset: 20 N, its limit), and the
    offset decays as r(t) = r'(0) t exp(-ωt)."""
    from pjnn_sym.study import lqr_peer_weights
    from pjnn_sym.peers import infinite_horizon_lqr
    peer = infinite_horizon_lqr(cart, *lqr_peer_weights(cart.dynamics.n))
    x0 = rig_start(cart.plan, cart.design.reference.dq0)
    xc = peer.start_state(x0)
    np.testing.assert_allclose(xc, [0.0, -cart.plan.dq0[0]], atol=1e-12)
    _, tau = (np.array(v).ravel() for v in peer.step(xc, x0, 0.0))
    _, kick = (np.array(v).ravel() for v in peer.step(np.zeros(2), x0, 0.0))
    assert abs(tau[0]) < 1.0 and abs(kick[0]) == 20.0, (tau, kick)
    for _ in range(1000):  # 1 s of the offset's own dynamics
        xc = np.array(peer.step(xc, x0, 0.0)[0]).ravel()
    v0, omega = -cart.plan.dq0[0], peer.omega
    assert xc[0] == pytest.approx(v0 * 1.0 * np.exp(-omega), rel=1e-9)


@pytest.mark.parametrize("kwargs, field", [
    (dict(starts=()), "--starts"), (dict(starts=(0.7,)), "--starts"),
    (dict(band=0.0), "band"), (dict(window=(5.0, 25.0)), "window"),
    (dict(controllers=()), "controllers"), (dict(seeds=0), "--seeds"),
])
def test_bad_scenario_is_rejected(kwargs, field):
    with pytest.raises(ValidationError, match=field):
        Scenario(**kwargs)


def test_readme_table_is_the_reports():
    """docs/study.md's results table is the one report.md was written with (no hand edits)."""
    report = (ROOT / "generated" / "cart_pendulum" / "report.md").read_text()
    readme = (ROOT / "docs" / "study.md").read_text()
    study = report[report.index(STUDY_MARKER):]
    table = [line for line in study.split("### Results")[1].splitlines() if line.startswith("|")]
    assert len(table) >= 6
    for line in table:
        assert line in readme, line


@pytest.mark.parametrize("text", ["cart.mass=20", "wheel.mass=+1%", "pole.colour=+1%",
                                  "pole.mass=-100%"])
def test_bad_mismatch_is_rejected(cart, text):
    with pytest.raises(ValidationError, match="--mismatch"):
        parse_mismatch(text, cart.design.robot)


def test_committed_report_is_current():
    """generated/cart_pendulum/report.md names the SHA-256 of the manifest it was made for."""
    folder = ROOT / "generated" / "cart_pendulum"
    sha = hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    report = (folder / "report.md").read_text()
    assert re.search(rf"`{sha}`", report), "report.md is stale: run `make demo`"
    for figure in re.findall(r"\(plots/([\w.]+\.png)\)", report):
        assert (folder / "plots" / figure).is_file(), figure


def test_simulate_command_writes_report_and_plots(tmp_path, capsys):
    out = with_certificate("cart_pendulum", tmp_path / "cart")
    code = main(["simulate", str(design_path("cart_pendulum")), "--seeds", "1", "--starts", "0",
                 "--t-end", "6", "--controllers", "honn,lqr", "--out", str(out), "--quiet"])
    assert code == 0
    report = (out / "report.md").read_text()
    assert "| HONN, fitted initial weights (the design's) | 1 | 0 |" in report
    assert {p.name for p in (out / "plots").glob("study_*.png")} >= {
        "study_pole.png", "study_actuated.png", "study_force.png", "study_tracking_band.png"}
    assert (out / "manifest.json").is_file()  # the folder was generated first


@pytest.mark.parametrize("args, field", [
    (["--mismatch", "cart.mass=+20"], "--mismatch"),
    (["--seeds", "0"], "--seeds"),
    (["--starts", "a,b"], "--starts"),
    (["--noise", "0.1"], "--noise"),
    (["--controllers", "pid"], "controllers"),
])
def test_simulate_rejects_bad_options_before_writing(tmp_path, capsys, args, field):
    out = tmp_path / "never"
    code = main(["simulate", str(design_path("cart_pendulum")), "--out", str(out), "--quiet",
                 "--t-end", "2", *args])
    assert code == 2
    assert field in capsys.readouterr().err
    assert not out.exists()


def test_lqr_peer_is_the_dare_gain_of_the_zero_order_hold_model(builds):
    """The peer's discretisation equals scipy's ``cont2discrete`` (ZOH), its gain is a fixed
    point of the Riccati iteration (checked through a Lyapunov equation), and the sampled loop
    is stable at the controller's period on every shipped design
    with a controller (the continuous gain put a 5300 1/s mode on the rail arm's elbow)."""
    from scipy.signal import cont2discrete

    from pjnn_sym.peers import infinite_horizon_lqr, zero_order_hold
    from pjnn_sym.study import lqr_peer_weights

    rng = np.random.default_rng(2)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    A_d, B_d = zero_order_hold(A, B, 0.01)
    reference = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), 0.01, method="zoh")
    assert np.allclose(A_d, reference[0], atol=1e-13) and np.allclose(B_d, reference[1], atol=1e-13)
    from scipy.linalg import solve_discrete_lyapunov

    for name in ("cart_pendulum", "gantry_pendulum", "rail_arm"):
        b = builds[name]
        Q, R = lqr_peer_weights(b.dynamics.n)
        peer = infinite_horizon_lqr(b, Q, R)
        A_d, B_d = zero_order_hold(peer.A, peer.B, b.design.controller.dt)
        closed = A_d - B_d @ peer.K
        assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0, name
        # optimality without the DARE solver: the cost-to-go of the peer's own gain, from a
        # Lyapunov equation, gives back the same gain (the Riccati fixed point)
        P = solve_discrete_lyapunov(closed.T, Q + peer.K.T @ R @ peer.K)
        again = np.linalg.solve(R + B_d.T @ P @ B_d, B_d.T @ P @ A_d)
        assert relative_error(again, peer.K) <= 1e-6, name


def test_learning_error_is_one_from_zero_weights_and_the_fit_error_from_the_fit(cart):
    """ε_X of :mod:`pjnn_sym.learning` on the nominal plant: zero weights are exactly 1; the
    design's fitted weights are within 5× of the fit's held-out error (1.0e-3, 9.3e-4)."""
    c = cart.controller
    zero = np.zeros((1, 1, c.nxc))
    fitted = c.xc0[None, None, :]
    le_zero = learning_error(c, cart.design.reference, cart.lqr, cart.partition, np.array([0.0]), zero)
    le_fit = learning_error(c, cart.design.reference, cart.lqr, cart.partition, np.array([0.0]), fitted)
    for block in ("K", "L", "T", "G", "v"):
        assert le_zero.error[block][0, 0] == pytest.approx(1.0, rel=1e-12), block
        bound = 5 * c.fits["v" if block == "v" else "gains"].relative()
        assert le_fit.error[block][0, 0] < bound, (block, le_fit.error[block][0, 0])
    # on a mis-modelled plant the nominal fit is measurably off the true ideal gains
    true = partition(derive(perturbed_robot(cart.design.robot,
                                            parse_mismatch(MISMATCH, cart.design.robot))))
    le_true = learning_error(c, cart.design.reference, cart.lqr, true, np.array([0.0]), fitted)
    assert le_true.error["K"][0, 0] > 0.1


def _short_cart_study(out, controllers: str, *flags) -> str:
    """`pjnn-sym simulate` of the cart-pendulum, one 6 s path from 0.05 rad; the report."""
    with_certificate("cart_pendulum", out)
    code = main(["simulate", str(design_path("cart_pendulum")), "--seeds", "1", "--starts",
                 "0.05", "--t-end", "6", "--controllers", controllers, *flags, "--out", str(out),
                 "--quiet"])
    assert code == 0
    return (out / "report.md").read_text()


@pytest.mark.slow
def test_simulate_ablation_writes_every_variant(tmp_path):
    """`pjnn-sym simulate --ablation`: the study table has a row per ablation variant, the
    learning table a row per adaptive controller that stood, and the nominal-model peer runs."""
    out = tmp_path / "cart"
    report = _short_cart_study(out, "honn,nominal", "--ablation")
    for key, (label, _) in ABLATIONS.items():
        assert f"| {label} |" in report, key
    assert "model-based on the nominal model" in report
    assert "### What the adaptation learns" in report and (out / "plots" / "study_learning.png").is_file()


@pytest.mark.slow
def test_simulate_with_the_designs_encoders(tmp_path, capsys):
    """`pjnn-sym simulate --encoders`: the controllers see the declared encoders through the
    design's velocity filter (the report says so, and the HONN loop still stands); a design
    without sensing is refused by name, before anything is written."""
    report = _short_cart_study(tmp_path / "cart", "honn,lqr", "--encoders")
    assert "what the controllers see: encoders 0.0001, 0.00153" in report
    assert "Hz low-pass" in report
    assert "| HONN, fitted initial weights (the design's) | 1 | 0 |" in report  # it stood
    bad = tmp_path / "gantry"
    assert main(["simulate", str(design_path("gantry_pendulum")), "--encoders", "--out",
                 str(bad), "--quiet"]) != 0
    assert "--encoders" in capsys.readouterr().err and not bad.exists()


def test_simulate_writes_outside_generated_and_exits_3_on_a_failed_requirement(tmp_path):
    """`pjnn-sym simulate DESIGN` without --out writes studies/<name>/ under the working folder,
    starting from generated/<name>/'s numbers and certificate (reused: nothing is certified),
    and leaves generated/ as it was; a study whose requirement line fails (noise 100x the
    design's: the pole falls) exits 3 with the failed requirement on stderr, its folder
    written."""
    shipped = with_certificate("cart_pendulum", tmp_path / "generated" / "cart_pendulum")
    before = {p.name: p.read_bytes() for p in shipped.iterdir()}
    run = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "simulate",
                          str(design_path("cart_pendulum")), "--seeds", "1", "--starts", "0",
                          "--t-end", "6", "--controllers", "honn", "--noise", "1,0.1"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=1800)
    assert run.returncode == 3, run.stderr
    assert "requirement(s) of design 'cart_pendulum' failed in this study" in run.stderr
    assert "no path with |pole| >= 0.5 rad" in run.stderr
    assert "FAIL: no path with |pole| >= 0.5 rad" in run.stdout
    assert "certify" not in run.stderr  # no progress bar of a certificate: it was reused
    study = tmp_path / "studies" / "cart_pendulum"
    assert (study / "report.md").is_file()
    assert (study / "numbers.json").read_bytes() == before["numbers.json"]
    assert {p.name: p.read_bytes() for p in shipped.iterdir()} == before
