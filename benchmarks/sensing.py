"""The closed loop fed as a rig feeds it: encoders, estimated velocities and measurement delay.

Every controller of the tracking study sees the measurement of a :class:`pjnn_sym.sensing.Sensing`
(encoder quantisation, velocities by backward difference, optionally low-passed, a pure delay)
instead of the exact state, on the four plants of ``benchmarks/robustness.py`` that the design
never saw. The delay margin is the largest pure delay of the measurement (whole periods) at which
every path still stands, found by a doubling search then bisection per controller.

Writes ``docs/sensing.md``. Run: ``python benchmarks/sensing.py [--seeds 5] [--noise-scale 1]``
(about 10 minutes on 2 cores with the defaults).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from robustness import PLANTS

from pjnn_sym.campaign import clopper_pearson_upper
from pjnn_sym.pipeline import build
from pjnn_sym.sensing import make_sensing
from pjnn_sym.study import Scenario, parse_mismatch, run_study
from pjnn_sym.workflow import load_design

ROOT = Path(__file__).resolve().parents[1]

COUNTS = 4096  # encoder counts per turn of the pole
CART_RESOLUTION = 1e-4  # m, 0.1 mm
SENSING = {
    "exact state": None,
    "velocity: backward difference": dict(velocity="difference"),
    "velocity: difference, 200 Hz low-pass": dict(velocity="filter", cutoff=200.0),
    "velocity: difference, 100 Hz low-pass": dict(velocity="filter", cutoff=100.0),
    "encoders 0.1 mm / 4096, 100 Hz low-pass": dict(
        resolution=[CART_RESOLUTION, 2 * math.pi / COUNTS], velocity="filter", cutoff=100.0),
    "encoders 0.1 mm / 4096, 50 Hz low-pass": dict(
        resolution=[CART_RESOLUTION, 2 * math.pi / COUNTS], velocity="filter", cutoff=50.0),
}
CONTROLLERS = ("honn", "nominal", "lqr")


def _cell(b, design, sensing, seeds, noise, controllers, plants=PLANTS):
    """Per controller: (paths, falls, stood RMS values, peak force) over the plants."""
    out = {k: [0, 0, [], 0.0] for k in controllers}
    for spec in plants.values():
        scenario = Scenario(mismatch=parse_mismatch(spec, design.robot), noise=noise,
                            seeds=seeds, controllers=controllers,
                            sensing=make_sensing(design.robot.n, sensing))
        for key, m in run_study(b, scenario, progress=False).metrics.items():
            stood = np.isnan(m.fell_at)
            cell = out[key]
            cell[0] += m.rms.size
            cell[1] += int((~stood).sum())
            cell[2] += m.rms[stood].tolist()
            cell[3] = max(cell[3], float(np.max(m.peak_force[stood], initial=0.0)))
    return out


def delay_margin(b, design, controller, seeds, noise, plant, limit=64):
    """The largest delay (periods) at which every path on ``plant`` stands, and the first at
    which one falls (``limit`` if none fell up to it)."""
    def stands(k):
        cell = _cell(b, design, dict(delay=k) if k else None, seeds, noise, (controller,),
                     {"p": plant})[controller]
        return cell[1] == 0

    good, bad = 0, None
    k = 1
    while k <= limit:
        if stands(k):
            good, k = k, 2 * k
        else:
            bad = k
            break
    if bad is None:
        return good, limit
    while bad - good > 1:
        mid = (good + bad) // 2
        good, bad = (mid, bad) if stands(mid) else (good, mid)
    return good, bad


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", type=Path, default=ROOT / "designs" / "cart_pendulum.py")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--target-seeds", type=int, default=25,
                        help="seeds of the design's own ctrl_step_q row (8x this paths)")
    parser.add_argument("--noise-scale", type=float, default=1.0,
                        help="multiple of the design's noise gains")
    parser.add_argument("--noise", type=str, default=None,
                        help="explicit noise gains, comma-separated (overrides --noise-scale)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "sensing.md")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    design = load_design(args.design)
    b = build(design)
    dt = design.controller.dt
    noise = tuple(float(v) for v in args.noise.split(",")) if args.noise else \
        tuple(args.noise_scale * v for v in design.controller.noise)
    lines = ["| sensing | controller | paths | fell | P(fall) 95 % upper | pole RMS median / max "
             "(rad) | peak force (N) |", "|---|---|---|---|---|---|---|"]
    rows = dict(SENSING)
    est = b.estimator
    if est is not None:  # what ctrl_step_q does: the design's encoders and chosen filter
        rows[f"ctrl_step_q as generated: encoders {', '.join(f'{r:.3g}' for r in est.sensing.resolution)}, "
             f"{est.sensing.cutoff:g} Hz low-pass"] = dict(
                 resolution=list(est.sensing.resolution), velocity="filter",
                 cutoff=est.sensing.cutoff)
    for label, options in rows.items():
        seeds = args.target_seeds if label.startswith("ctrl_step_q") else args.seeds
        for key, (paths, fell, rms, force) in _cell(b, design, options, seeds, noise,
                                                     CONTROLLERS).items():
            stat = f"{np.median(rms):.2e} / {np.max(rms):.2e}" if rms else "-"
            lines.append(f"| {label} | {key} | {paths} | {fell} | "
                         f"{clopper_pearson_upper(fell, paths):.3g} | {stat} | {force:.1f} |")
        print(lines[-1], flush=True)
    margins = ["| controller | stands with a delay of | falls with a delay of |", "|---|---|---|"]
    plant = PLANTS["U1"]
    for key in CONTROLLERS:
        good, bad = delay_margin(b, design, key, args.seeds, noise, plant)
        margins.append(f"| {key} | {good} periods ({good * dt * 1e3:g} ms) | "
                       f"{bad} periods ({bad * dt * 1e3:g} ms) |")
        print(margins[-1], flush=True)
    text = (f"# Sensing: encoders, estimated velocities, delay\n\n"
            f"Measured by `python benchmarks/sensing.py {' '.join(sys.argv[1:])}` on "
            f"`{args.design.relative_to(ROOT)}` "
            f"({time.perf_counter() - tic:.0f} s). Each row: {8 * args.seeds} paths ({args.seeds} "
            f"seeds x 2 pole starts x the 4 unseen plants of docs/robustness.md; the ctrl_step_q "
            f"row {8 * args.target_seeds}), 20 s, noise gains "
            f"{', '.join(f'{v:g}' for v in noise)} (the design's: "
            f"{', '.join(f'{v:g}' for v in design.controller.noise)}), the "
            f"design's actuator limit, period {dt * 1e3:g} ms. The low-pass is first order on the "
            f"backward difference of the (quantised) positions; a 100 Hz filter lags by about "
            f"1.6 ms.\n\n" + "\n".join(lines) +
            f"\n\n## Delay margin\n\nThe largest pure delay of the whole measurement (exact "
            f"positions and velocities, delayed) at which all {2 * args.seeds} paths on plant U1 "
            f"(`{plant}`) stand; doubling search, then bisection.\n\n" + "\n".join(margins) + "\n")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
