"""``pjnn-sym campaign``: the grid, the per-path table, resuming a killed run, and the same rows
from every engine (this process, a LocalCluster of one and of two workers, and a real Dask
scheduler with two workers started as separate processes on the loopback interface)."""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import ROOT, relative_error
from pjnn_sym import codegen, runner
from pjnn_sym.campaign import (CampaignSpec, clopper_pearson_upper, columns, run_campaign,
                               setup, summary)
from pjnn_sym.dynamics import derive
from pjnn_sym.errors import ValidationError
from pjnn_sym.sde import plant_step
from pjnn_sym.simulate import simulate
from pjnn_sym.study import parse_mismatch, perturbed_robot

NAME = "cart_pendulum"
MISMATCH = "cart.mass=+20%,pole.mass=+15%,pole.length=-5%"
SPEC = CampaignSpec(paths=24, mismatch=("nominal", MISMATCH), noise_scale=(1.0, 60.0), seed=5,
                    t_end=2.0, window=(0.5, 1.9))


@pytest.fixture(scope="module")
def cart(builds):
    return builds[NAME]


@pytest.fixture(scope="module")
def reference(cart, tmp_path_factory):
    """The campaign in this process, one chunk per point."""
    return run_campaign(cart, SPEC, tmp_path_factory.mktemp("serial") / "c", engine="serial",
                        chunk=256, progress=False)


def _frame(table) -> dict:
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}


def _same_rows(a, b) -> None:
    """Row for row, NaN equal to NaN."""
    assert a.column_names == b.column_names and a.num_rows == b.num_rows
    fa, fb = _frame(a), _frame(b)
    for name in a.column_names:
        if fa[name].dtype == object:
            assert list(fa[name]) == list(fb[name]), name
        else:
            np.testing.assert_array_equal(fa[name], fb[name], err_msg=name)


def test_table_has_a_row_per_path_and_the_report_states_the_bounds(cart, reference):
    table = reference.table
    assert table.column_names == list(columns(cart))
    assert table.num_rows == 4 * 24
    frame = _frame(table)
    assert list(frame["point"]) == [p for p in range(4) for _ in range(24)]
    assert list(frame["path"]) == list(range(24)) * 4
    assert set(frame["mismatch"]) == {"nominal", MISMATCH}
    assert np.array_equal(np.isnan(frame["fell_at"]), ~frame["fell"])
    assert np.array_equal(np.isnan(frame["rms"]), frame["fell"])
    on_disk = pq.read_table(reference.out / "paths.parquet")
    _same_rows(on_disk, table)
    rows = summary(table, SPEC)
    for row in rows:
        sel = frame["point"] == row["point"]
        stood = sel & ~frame["fell"]
        assert row["falls"] == int(frame["fell"][sel].sum())
        assert row["rms_p95"] == pytest.approx(np.percentile(frame["rms"][stood], 95), rel=1e-12)
    quiet = [r for r in rows if r["falls"] == 0]
    assert quiet  # the design's noise: nothing falls in 2 s
    for row in quiet:  # the closed form with no fall: 1 - 0.05^(1/n)
        assert row["fall_bound"] == pytest.approx(1 - 0.05 ** (1 / 24), rel=1e-9)
    assert clopper_pearson_upper(3, 3) == 1.0
    report = (reference.out / "report.md").read_text()
    assert f"{rows[0]['fall_bound']:.3g}" in report and MISMATCH in report
    assert (reference.out / "campaign.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (reference.out / "chunks").exists()


def test_rows_are_the_casadi_loop_on_the_mis_modelled_plant(cart, reference):
    """Rows of the mis-modelled, 60× noise point recomputed by the CasADi loop on that plant's
    own derivation with the runner's increments: three that stood (RMS, peaks and travel to
    1e-9) and one that fell (at the same sample)."""
    s = setup(cart, SPEC)
    point = 3
    frame = _frame(reference.table)
    here = frame["point"] == point
    stood = np.nonzero(here & ~frame["fell"])[0][:3]
    fell = np.nonzero(here & frame["fell"])[0][:1]
    assert stood.size == 3 and fell.size == 1  # 60x the design's noise: some fall
    chosen = frame["path"][np.concatenate([stood, fell])]
    robot = perturbed_robot(cart.design.robot, parse_mismatch(MISMATCH, cart.design.robot))
    truth = plant_step(derive(robot), s.dt, cart.design.controller.noise)
    increments = np.sqrt(s.dt) * 60.0 * runner.normals(SPEC.seed, chosen, s.steps, 2)
    paths = simulate(cart.controller.step, s.xc0, truth, s.x0, range(4), s.dt, s.t0,
                     s.t0 + s.steps * s.dt, increments=increments, progress=False,
                     engine="casadi")
    k = int(np.argmax(np.abs(paths.x[3, :, 1]) >= 0.5))
    assert k > 0 and frame["fell_at"][fell[0]] == paths.t[k]  # falls where CasADi's path does
    rows = stood
    paths = dataclasses.replace(paths, x=paths.x[:3], tau=paths.tau[:3])
    q_b = paths.x[:, :, 1]
    assert not np.abs(q_b).max() >= 0.5  # these three stood
    lo, hi = s.window
    rms = np.sqrt(np.mean((q_b - s.q_bd)[:, lo:hi + 1] ** 2, axis=1))
    assert relative_error(frame["rms"][rows], rms) < 1e-9
    assert relative_error(frame["peak_effort"][rows], np.abs(paths.tau).max(axis=(1, 2))) < 1e-9
    assert relative_error(frame["travel_min"][rows], paths.x[:, :, 0].min(axis=1)) < 1e-9
    assert relative_error(frame["travel_max"][rows], paths.x[:, :, 0].max(axis=1)) < 1e-9


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, each worker with its
    own compile cache (as on another machine)."""
    from distributed import Client

    base = tmp_path_factory.mktemp("dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    logs = []
    procs = []

    def start(args, log, env=None):
        handle = open(base / log, "w")
        logs.append(handle)
        procs.append(subprocess.Popen([sys.executable, "-m", *args], stdout=handle,
                                      stderr=subprocess.STDOUT, env=env, cwd=base))

    start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", port,
           "--no-dashboard"], "scheduler.log")
    caches = []
    for i in range(2):
        cache = base / f"cache{i}"
        caches.append(cache)
        start(["distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1",
               "--no-dashboard", "--name", f"worker{i}", "--local-directory", str(base / f"w{i}")],
              f"worker{i}.log", dict(os.environ, PJNN_SYM_CACHE=str(cache)))
    try:
        deadline = time.time() + 90
        while True:
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(2, timeout=60)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        yield address, caches
    finally:
        for proc in procs[::-1]:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for handle in logs:
            handle.close()


@pytest.mark.slow
def test_every_engine_and_chunking_gives_the_same_rows(cart, reference, dask_scheduler,
                                                       tmp_path):
    """Rows equal with: this process in chunks of 5; a LocalCluster of one worker (chunks of 7)
    and of two (chunks of 11); the external scheduler's two workers (chunks of 4), which each
    compiled the runner in their own cache."""
    address, caches = dask_scheduler
    runs = {"serial/5": dict(engine="serial", chunk=5),
            "local 1/7": dict(engine="local", workers=1, chunk=7),
            "local 2/11": dict(engine="local", workers=2, chunk=11),
            "dask/4": dict(engine="dask", scheduler=address, chunk=4)}
    for label, options in runs.items():
        result = run_campaign(cart, SPEC, tmp_path / label.replace("/", "_").replace(" ", ""),
                              progress=False, **options)
        _same_rows(result.table, reference.table)
        assert result.ran == reference.table.num_rows, label
    for cache in caches:  # both remote workers ran tasks (each compiled the program once)
        assert len(list((cache / "runner").glob("*.so"))) == 1, cache


@pytest.mark.slow
def test_a_killed_campaign_resumes_to_the_same_table(cart, tmp_path):
    """SIGKILL the CLI mid-run; the same command again runs only the missing chunks (at most
    the one in flight was lost) and writes the uninterrupted run's paths.parquet."""
    spec = CampaignSpec(paths=300, mismatch=("nominal", MISMATCH), noise_scale=(1.0,), seed=2,
                        t_end=8.0, window=(1.0, 7.0))
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "pjnn_sym.cli", "campaign", str(ROOT / "designs" /
               f"{NAME}.py"), "--paths", "300", "--mismatch", "nominal", "--mismatch", MISMATCH,
               "--seed", "2", "--t-end", "8", "--window", "1,7", "--engine", "serial",
               "--chunk", "6", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not (out / "chunks").exists() or len(list((out / "chunks").glob("*.parquet"))) < 5:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "paths.parquet").exists()
    kept = len(list((out / "chunks").glob("point*.parquet")))
    assert 5 <= kept < 100
    rerun = subprocess.run(command[:-1], capture_output=True, text=True, check=True)
    assert f"{kept * 6} resumed" in rerun.stdout, rerun.stdout
    whole = run_campaign(cart, spec, tmp_path / "whole", engine="serial", chunk=50,
                         progress=False)
    _same_rows(pq.read_table(out / "paths.parquet"), whole.table)


def test_bad_arguments_are_refused_before_anything_is_written(cart, reference, tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ValidationError, match="--paths"):
        CampaignSpec(paths=0)
    with pytest.raises(ValidationError, match="--noise-scale"):
        CampaignSpec(paths=3, noise_scale=(1.0, -2.0))
    with pytest.raises(ValidationError, match="--mismatch"):
        run_campaign(cart, CampaignSpec(paths=3, mismatch=("cart.mas=+3%",)), out,
                     engine="serial", progress=False)
    with pytest.raises(ValidationError, match="--t-end"):
        run_campaign(cart, CampaignSpec(paths=3, t_end=5000.0, window=(1.0, 2.0)), out,
                     engine="serial", progress=False)
    with pytest.raises(ValidationError, match="--scheduler"):
        run_campaign(cart, SPEC, out, engine="local", scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ValidationError, match="--workers"):
        run_campaign(cart, SPEC, out, engine="serial", workers=2)
    assert not out.exists()
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("keep me")
    with pytest.raises(ValidationError, match="holds no campaign"):
        run_campaign(cart, SPEC, foreign, engine="serial", progress=False)
    assert sorted(p.name for p in foreign.iterdir()) == ["chapter1.tex"]
    other = CampaignSpec(paths=25, mismatch=SPEC.mismatch, noise_scale=SPEC.noise_scale,
                         seed=SPEC.seed, t_end=SPEC.t_end, window=SPEC.window)
    with pytest.raises(ValidationError, match="paths: 24 there, 25 here"):
        run_campaign(cart, other, reference.out, engine="serial", progress=False)


@pytest.mark.slow
def test_cli_campaign_writes_the_folder(tmp_path):
    out = tmp_path / "cli"
    result = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "campaign",
                             str(ROOT / "designs" / f"{NAME}.py"), "--paths", "8",
                             "--noise-scale", "1,2", "--t-end", "1", "--window", "0.2,0.9",
                             "--engine", "serial", "--out", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "16 paths" in result.stdout
    assert sorted(p.name for p in out.iterdir()) == ["campaign.json", "campaign.png",
                                                     "paths.parquet", "report.md"]
    bad = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "campaign",
                          str(ROOT / "designs" / f"{NAME}.py"), "--paths", "8", "--window", "5",
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True)
    assert bad.returncode == 2 and "--window" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()
    lag = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "campaign",
                          str(ROOT / "designs" / f"{NAME}.py"), "--paths", "8", "--rig", "design",
                          "--lag=-0.01", "--out", str(tmp_path / "lag")], capture_output=True,
                         text=True)
    assert lag.returncode == 2 and "--lag" in lag.stderr and "Traceback" not in lag.stderr
    assert not (tmp_path / "lag").exists()


def test_a_campaign_behind_the_rig_runs_the_certificates_loop(cart, tmp_path):
    """``--rig design`` is the certificate's rig and measurement: the campaign's rows are the
    certificate runner's paths, path for path; overrides change one option of the base; bad
    values are refused naming the flag, before anything is written."""
    from pjnn_sym.certify import _run, measurement_of
    from pjnn_sym.workflow import campaign_rig, run_campaign_design

    design = cart.design
    assert campaign_rig(design) is None
    assert campaign_rig(design, "design") == design.envelope.rig
    lagged = campaign_rig(design, None, {"lag": (0.03,), "delay": None})
    assert lagged.lag == (0.03,) and lagged.delay == 1 and lagged.viscous == (0.0, 0.0)
    slower = campaign_rig(design, "design", {"lag": (0.04,)})
    assert slower.lag == (0.04,) and slower.coulomb == design.envelope.rig.coulomb
    for options, flag in (({"lag": (-0.01,)}, "--lag"), ({"delay": 99}, "--delay"),
                          ({"jitter": 0.7}, "--jitter"), ({"coulomb": (1.0,)}, "--coulomb"),
                          ({"friction": 1.0}, "rig options")):
        with pytest.raises(ValidationError, match=flag):
            campaign_rig(design, "design", options)
    with pytest.raises(ValidationError, match="--rig"):
        campaign_rig(design, "lab")
    spec = dataclasses.replace(SPEC, paths=4, mismatch=("nominal",), noise_scale=(2.0,),
                               rig=design.envelope.rig)
    result = run_campaign_design(design, spec, tmp_path / "rig", engine="serial",
                                 progress=False)
    prog = runner.artefact_program(codegen.generate(cart), cart,
                                   measurement_of(cart))
    expected = _run(prog, setup(cart, spec), spec, "serial", None, False, NAME)[0]["metrics"]
    rows = _frame(result.table)
    np.testing.assert_array_equal(rows["rms"], expected[:, 2])
    np.testing.assert_array_equal(rows["peak_effort"], expected[:, 3])
    ideal = run_campaign(cart, dataclasses.replace(spec, rig=None), tmp_path / "ideal",
                         engine="serial", progress=False)
    assert np.all(_frame(ideal.table)["rms"] != rows["rms"])  # the rig is in the loop
    report = (result.out / "report.md").read_text()
    assert "- rig: cart lag 20 ms" in report and "2 period(s) of measurement delay" in report
    later = dataclasses.replace(spec, rig=campaign_rig(design, "design", {"delay": 3}))
    delayed = run_campaign_design(design, later, tmp_path / "delayed", engine="serial",
                                  progress=False)
    expected = _run(prog, setup(cart, later), later, "serial", None, False, NAME)[0]["metrics"]
    np.testing.assert_array_equal(_frame(delayed.table)["rms"], expected[:, 2])
    assert np.all(_frame(delayed.table)["rms"] != rows["rms"])  # the third period is in the loop
    sticky = dataclasses.replace(spec, rig=campaign_rig(design, "design", {"coulomb": (1e3, 0.0)}))
    with pytest.raises(ValidationError, match=r"--coulomb\[0\] \(cart\)"):
        run_campaign_design(design, sticky, tmp_path / "sticky", engine="serial", progress=False)
    assert not (tmp_path / "sticky").exists()
