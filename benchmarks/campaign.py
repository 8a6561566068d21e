"""Campaign throughput, side by side with its peers in one run: writes benchmarks/CAMPAIGN.md.

    python benchmarks/campaign.py [--quick] [--million] [--out benchmarks/CAMPAIGN.md]

Every rate is closed-loop periods (path-steps) per second of the cart-pendulum's HONN controller
on its plant with noise, measured in this run, each figure the median of ``repeats`` runs timed
in turn with the others (ratios of medians; the range beside):

* **compiled loop** — the single-core closed loop of benchmarks/run.py (one path, the generated
  ``controller_step`` + ``plant_step``, xorshift/Box–Muller increments): the reference;
* **runner, in process** — :func:`pjnn_sym.runner.run_block` over a block of paths (the
  generated ``controller_step`` + ``plant_step_p``, Philox increments, per-path metrics), as
  this machine compiles it (``runner.compile_flags()``) and, its peer, the portable build
  (``runner.CFLAGS`` alone, without ``-mavx``): the same values, bit for bit;
* **runner behind the certificate's rig** — ``run_chunk`` of 64 paths of the loop the
  certificate runs (the design's encoders and estimator, two periods of delay, 20 ms of lag,
  cart friction; 2x the noise), both builds;
* **campaign, 1 and 2 local workers** — ``run_campaign`` on a Dask ``LocalCluster`` (time from
  the first task to the last result: the cluster's start-up is reported apart);
* **floor** — the operations of ``controller_step`` and ``plant_step_p`` times the ns per
  operation of the calibration kernel of benchmarks/run.py, timed in turn (the increments'
  Philox and Box–Muller are not in the count, so the ratio to the floor includes them);
* **simulate (CasADi)** — ``simulate(engine="casadi")``: ``mapaccum`` × ``map`` over 8 paths, the
  path ``pjnn-sym simulate`` took before the runner;
* **numpy batch** — benchmarks/numpy_batch.py: every path of a block as one array, the same
  controller and model written with numpy (the best block size of those tried).

**The cart's certificate** — ``certify(b)`` of the shipped cart-pendulum as its design script
runs it (threads, one per core; its envelope's paths behind the rig, the long run, the margin
searches), once per round: the wall time against the 60 s target, and its path-steps per second.

``--million`` also runs a 10^6-path campaign with a 0.2 s horizon on two local workers and
samples the resident memory of the driver and the workers (psutil) every 0.2 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from harness import calibration_function, function_harness, operation_count, run_ns, SETS
from numpy_batch import numpy_batch_loop
from run import closed_loop_program

from pjnn_sym import codegen, runner
from pjnn_sym.campaign import CampaignSpec, run_campaign, run_chunk, setup
from pjnn_sym.certify import certify, measurement_of
from pjnn_sym.pipeline import build
from pjnn_sym.simulate import simulate
from pjnn_sym.workflow import load_design

HERE = Path(__file__).resolve().parent


def spread(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):.3g} ({v.min():.3g}–{v.max():.3g})"


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def runner_rate(prog, s, paths: int) -> float:
    """Path-steps per second of one run_block call of ``paths`` paths, in this process."""
    start = time.perf_counter()
    block = runner.run_block(prog, np.tile(s.x0, (paths, 1)), s.xc0, s.parameters[0],
                             seed=0, first_path=0, steps=s.steps, t0=s.t0, dt=s.dt, q_bd=s.q_bd,
                             window=s.window, fall_angle=s.fall_angle)
    seconds = time.perf_counter() - start
    return float(block.column("steps").sum()) / seconds


def rig_rate(prog, s) -> float:
    """Path-steps per second of one chunk of the certificate's loop (``run_chunk``: 64 paths
    behind the rig of ``s``), in this process."""
    start = time.perf_counter()
    result = run_chunk(prog, s, 0, 0, 64)
    seconds = time.perf_counter() - start
    return float(result["metrics"][:, 5].sum()) / seconds


def campaign_rate(b, prog, spec, workers: int, work: Path) -> tuple[float, float]:
    """Path-steps per second of a campaign on ``workers`` local workers, and the wall time
    including the cluster's start-up."""
    out = Path(tempfile.mkdtemp(dir=work))
    start = time.perf_counter()
    result = run_campaign(b, spec, out / "c", engine="local", workers=workers, chunk=100,
                          progress=False, prog=prog)
    wall = time.perf_counter() - start
    steps = spec.paths * len(spec.points()) * result.steps  # no path falls at the design noise
    return steps / result.seconds, wall


def certificate_steps(b, record: dict) -> float:
    """The closed-loop periods of a certificate's envelope paths and long run (a fallen path stops
    early, so this is an upper bound; the margin probes, about 7e6 periods on the cart, are not
    counted)."""
    dt = b.design.controller.dt
    steps = record["paths"] * record["requirements"]["horizon"] / dt
    long_run = record.get("long_run") or {}
    steps += long_run.get("paths", 0) * len(long_run.get("points", ())) \
        * long_run.get("horizon", 0.0) / dt
    return float(steps)


def memory_run(b, prog, work: Path) -> dict:
    """A 10^6-path campaign (0.2 s horizon) on two local workers; peak resident memory."""
    import psutil

    spec = CampaignSpec(paths=1_000_000, t_end=0.2, window=(0.05, 0.2))
    me = psutil.Process()
    peaks = {"driver": 0, "total": 0}
    done = threading.Event()

    def sample():
        while not done.is_set():
            try:
                procs = [me] + me.children(recursive=True)
                rss = [p.memory_info().rss for p in procs]
                peaks["driver"] = max(peaks["driver"], rss[0])
                peaks["total"] = max(peaks["total"], sum(rss))
            except psutil.Error:
                pass
            time.sleep(0.2)

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    start = time.perf_counter()
    result = run_campaign(b, spec, Path(tempfile.mkdtemp(dir=work)) / "million", engine="local",
                          workers=2, chunk=5000, progress=False, prog=prog)
    wall = time.perf_counter() - start
    done.set()
    thread.join()
    size = (result.out / "paths.parquet").stat().st_size
    return dict(paths=result.table.num_rows, wall=wall, seconds=result.seconds,
                steps=result.steps, driver=peaks["driver"], total=peaks["total"], file=size)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    parser.add_argument("--million", action="store_true", help="also the 10^6-path memory run")
    parser.add_argument("--out", default=str(HERE / "CAMPAIGN.md"))
    parser.add_argument("--work", default=str(HERE.parent / "build" / "bench_campaign"))
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 5
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    b = build(load_design(HERE.parent / "designs" / "cart_pendulum.py"))
    folder = codegen.write(codegen.generate(b), work / "cart_pendulum")
    prog = runner.artefact_program(codegen.generate(b), b)
    runner.load(prog)
    loop = closed_loop_program(b, work / "loop", folder / "cart_pendulum.c")
    spec = CampaignSpec(paths=200 if args.quick else 400, t_end=20.0)
    s = setup(b, spec)
    calib, calib_ops = calibration_function()
    calib_exe = function_harness(work / "calibration", calib,
                                 [np.random.default_rng(0).normal(size=(SETS, 32))])
    ops = operation_count(b.controller.step) + operation_count(b.plant_step_p)
    loop_steps = 400_000 if args.quick else 1_000_000
    portable = dataclasses.replace(prog, portable=True)
    runner.load(portable)
    # the certificate's loop: encoders, estimator, two periods of delay, lag and friction
    rigged = runner.artefact_program(codegen.generate(b), b, measurement_of(b))
    rigged_portable = dataclasses.replace(rigged, portable=True)
    env = b.design.envelope
    rig_spec = CampaignSpec(paths=64, noise_scale=(2.0,), t_end=20.0, start=env.start,
                            rig=env.rig)
    rig_setup = setup(b, rig_spec)
    for program in (rigged, rigged_portable):
        runner.load(program)
    cart = build(load_design(HERE.parent / "designs" / "cart_pendulum.py"))
    rates = {k: [] for k in ("loop", "runner", "portable", "rig", "rig_portable", "w1", "w2",
                             "casadi", "numpy", "floor")}
    certificate = {"wall": [], "steps": 0}
    walls = {"w1": [], "w2": []}
    numpy_blocks = (64, 512, 4096)
    numpy_best = {}
    for r in range(repeats):
        out = subprocess.run([str(loop), str(loop_steps)], capture_output=True, text=True,
                             check=True)
        rates["loop"].append(loop_steps / float(out.stdout.split()[0]))
        rates["runner"].append(runner_rate(prog, s, 100))
        rates["portable"].append(runner_rate(portable, s, 100))
        rates["rig"].append(rig_rate(rigged, rig_setup))
        rates["rig_portable"].append(rig_rate(rigged_portable, rig_setup))
        rates["floor"].append(1e9 / (ops * run_ns(calib_exe, 200_000) / calib_ops))
        for workers in (1, 2):
            rate, wall = campaign_rate(b, prog, spec, workers, work)
            rates[f"w{workers}"].append(rate)
            walls[f"w{workers}"].append(wall)
        start = time.perf_counter()
        simulate(b.controller.step, s.xc0, b.plant_step, s.x0, range(8), s.dt, s.t0,
                 s.t0 + 2000 * s.dt, progress=False, engine="casadi")
        rates["casadi"].append(8 * 2000 / (time.perf_counter() - start))
        for paths in numpy_blocks:
            numpy_best.setdefault(paths, []).append(
                paths * 100 / numpy_batch_loop(b, paths, 100, r))
        rates["numpy"].append(max(np.median(v) for v in numpy_best.values()))
        if not args.quick and r < 3:  # about a minute each
            start = time.perf_counter()
            record = certify(cart).record
            certificate["wall"].append(time.perf_counter() - start)
            certificate["steps"] = certificate_steps(cart, record)
    med = {k: float(np.median(v)) for k, v in rates.items()}
    floor_ns = 1e9 / med["floor"]
    step_ns = 1e9 / med["runner"]
    best_block = max(numpy_best, key=lambda k: np.median(numpy_best[k]))
    lines = ["# Campaign throughput", "",
             f"Generated by `python benchmarks/campaign.py{' --quick' if args.quick else ''}"
             f"{' --million' if args.million else ''}` on {platform.processor() or platform.machine()}, "
             f"{os.cpu_count()} cores, Python {platform.python_version()}; {repeats} rounds, "
             "medians (min–max). Method: the docstring of benchmarks/campaign.py.", "",
             "| loop (cart-pendulum, HONN, design noise) | path-steps/s | / compiled loop |",
             "|---|---|---|",
             f"| compiled loop of benchmarks/run.py (one path, one core) | {spread(rates['loop'])} | 1 |",
             f"| runner in process (run_block, 100 paths × {s.steps} steps) | "
             f"{spread(rates['runner'])} | {med['runner'] / med['loop']:.2f} |",
             f"| runner in process, portable build (CFLAGS alone) | "
             f"{spread(rates['portable'])} | {med['portable'] / med['loop']:.2f} |",
             f"| runner behind the certificate's rig (64 paths; encoders, estimator, delay, lag, "
             f"friction) | {spread(rates['rig'])} | {med['rig'] / med['loop']:.2f} |",
             f"| the same, portable build | {spread(rates['rig_portable'])} | "
             f"{med['rig_portable'] / med['loop']:.2f} |",
             f"| campaign, 1 local worker ({spec.paths} paths × {s.steps} steps) | "
             f"{spread(rates['w1'])} | {med['w1'] / med['loop']:.2f} |",
             f"| campaign, 2 local workers | {spread(rates['w2'])} | {med['w2'] / med['loop']:.2f} |",
             f"| floor: {ops} operations × calibrated ns/op | {spread(rates['floor'])} | "
             f"{med['floor'] / med['loop']:.2f} |",
             f"| simulate, CasADi mapaccum × map, 8 paths | {spread(rates['casadi'])} | "
             f"{med['casadi'] / med['loop']:.3f} |",
             f"| numpy batch (best of blocks {numpy_blocks}: {best_block}) | "
             f"{spread(rates['numpy'])} | {med['numpy'] / med['loop']:.4f} |", "",
             "numpy batch by block size (path-steps/s): " + ", ".join(
                 f"{k}: {np.median(v):.3g}" for k, v in numpy_best.items()), "",
             f"Wall time of one campaign including the LocalCluster's start-up: 1 worker "
             f"{spread(walls['w1'])} s, 2 workers {spread(walls['w2'])} s.", "",
             f"The runner as this machine compiles it ({' '.join(runner.host_flags()) or 'no host flags'}"
             f") runs {med['runner'] / med['portable']:.2f}× the portable build's path-steps/s, "
             f"{med['rig'] / med['rig_portable']:.2f}× behind the certificate's rig.",
             ""]
    if certificate["wall"]:
        wall = float(np.median(certificate["wall"]))
        lines += [f"The cart's certificate: {spread(certificate['wall'])} s wall, "
                  f"{certificate['steps']:.3g} path-steps ({certificate['steps'] / wall:.3g} "
                  "path-steps/s on every core).", ""]
    lines += ["## Targets", "",
             f"- {verdict(med['w1'] >= 0.8 * med['loop'])}: campaign per worker ≥ 0.8× the "
             f"compiled loop: {med['w1'] / med['loop']:.2f}×",
             f"- {verdict(med['w2'] >= 1.7 * med['w1'])}: two local workers ≥ 1.7× one: "
             f"{med['w2'] / med['w1']:.2f}×",
             f"- {verdict(step_ns <= 2 * floor_ns)}: per path-step within 2× of the floor: "
             f"{step_ns:.0f} ns against {floor_ns:.0f} ns ({step_ns / floor_ns:.2f}×)",
             f"- {verdict(med['w1'] >= 25 * med['casadi'])}: ≥ 25× the simulate path: "
             f"{med['w1'] / med['casadi']:.0f}× (one worker)",
             f"- {verdict(med['w1'] >= 3 * med['numpy'])}: ≥ 3× the numpy batch peer: "
             f"{med['w1'] / med['numpy']:.0f}× (one worker against numpy's best block)"]
    if certificate["wall"]:
        lines.append(f"- {verdict(wall <= 60.0)}: the cart's certificate in at most 60 s on "
                     f"{os.cpu_count()} cores: {wall:.1f} s")
    if args.million:
        m = memory_run(b, prog, work)
        gib = 2 ** 30
        lines += [f"- {verdict(m['total'] < gib)}: a 10^6-path campaign ({m['steps']} steps each) "
                  f"under 1 GiB resident on 2 workers: peak {m['total'] / gib:.2f} GiB in all "
                  f"(driver {m['driver'] / gib:.2f} GiB), {m['wall']:.0f} s wall, "
                  f"paths.parquet {m['file'] / 2 ** 20:.1f} MiB, {m['paths']} rows"]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
