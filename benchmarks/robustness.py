"""The closed loop over an uncertainty envelope: plants the design never saw x noise levels.

Every controller of the tracking study runs on the same paths (common random numbers): four
mis-modelled cart-pendulums (cart mass, pole mass and pole half-length each off by 8-25 %, none
of them the study's plant), at the noise of the robustness requirement (0.1 N/√s on the cart,
0.0075 N·m/√s on the pole: 10x and 7.5x the design's) and at twice it, pole starts 0 and
0.05 rad. Beside the shipped HONN controller (regressors ``"deviation"``) it runs the same
controller with the paper's regressors (``"state"``), which is the measurement behind that
design choice.

Noise levels: the design's own, and the requirement's at 1x and 2x. Writes ``docs/robustness.md`` (falls with their Clopper-Pearson 95 % upper bound, pole RMS
quantiles over [5, 18] s, peak force and force-rate RMS, pooled over the plants and per plant)
and ``build/robustness.parquet`` (one row per path).

Run: ``python benchmarks/robustness.py [--seeds 25] [--design designs/cart_pendulum.py]``
(about 10 minutes on 2 cores with the defaults: 200 paths per controller and noise level;
``make bench-robustness``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pjnn_sym.campaign import clopper_pearson_upper
from pjnn_sym.pipeline import build
from pjnn_sym.study import Scenario, parse_mismatch, run_study
from pjnn_sym.workflow import load_design

ROOT = Path(__file__).resolve().parents[1]

# mis-modelled plants the design and the tracking study never used (each factor off by 8-25 %)
PLANTS = {"U1": "cart.mass=-15%,pole.mass=+25%,pole.length=+10%",
          "U2": "cart.mass=+25%,pole.mass=-20%,pole.length=-12%",
          "U3": "cart.mass=-8%,pole.mass=-10%,pole.length=+25%",
          "U4": "cart.mass=+12%,pole.mass=+20%,pole.length=+18%"}
# N/√s on the cart, N·m/√s on the pole: the design's own noise, the robustness requirement's
NOISE = {"design": (0.01, 0.001), "1x": (0.1, 0.0075), "2x": (0.2, 0.015)}
PEERS = ("honn", "nominal", "model", "lqr")
VARIANT = ("honn_state", {"regressors": "state"}, "HONN with the paper's regressors (32)")


def run(design_path: Path, seeds: int) -> list[dict]:
    design = load_design(design_path)
    builds = {"": build(design)}
    name, changes, _ = VARIANT
    if design.controller.regressors != changes["regressors"]:
        builds[name] = build(dataclasses.replace(
            design, controller=dataclasses.replace(design.controller, **changes)))
    rows = []
    for level, noise in NOISE.items():
        for plant, spec in PLANTS.items():
            for variant, b in builds.items():
                scenario = Scenario(mismatch=parse_mismatch(spec, design.robot), noise=noise,
                                    seeds=seeds, controllers=("honn",) if variant else PEERS)
                tic = time.perf_counter()
                study = run_study(b, scenario, progress=False)
                for key, m in study.metrics.items():
                    label = variant or key
                    for i in range(m.rms.size):
                        rows.append(dict(noise=level, plant=plant, controller=label, path=i,
                                         fell=bool(np.isfinite(m.fell_at[i])),
                                         fell_at=float(m.fell_at[i]), rms=float(m.rms[i]),
                                         peak_force=float(m.peak_force[i]),
                                         force_rate=float(m.force_rate[i]),
                                         travel_min=float(m.travel[i, 0, 0]),
                                         travel_max=float(m.travel[i, 0, 1]),
                                         off_limits=bool(m.left_limits[i])
                                         if m.left_limits is not None else False))
                print(f"{level} {plant} {variant or 'peers'}: {time.perf_counter() - tic:.0f} s",
                      flush=True)
    return rows


def table(rows: list[dict], controllers: tuple) -> str:
    out = ["| noise | controller | paths | fell | P(fall) 95 % upper | pole RMS median / 95 % / "
           "max (rad) | peak force (N) | force-rate RMS median (N/s) | falls per plant | "
           "cart travel, min … max (m) | paths off the rail |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for level in NOISE:
        for ctrl in controllers:
            sel = [r for r in rows if r["noise"] == level and r["controller"] == ctrl]
            if not sel:
                continue
            fell = sum(r["fell"] for r in sel)
            stood = [r for r in sel if not r["fell"]]
            rms = np.array([r["rms"] for r in stood])
            force = max((r["peak_force"] for r in stood), default=float("nan"))
            rate = np.median([r["force_rate"] for r in stood]) if stood else float("nan")
            per = ", ".join(f"{p} {sum(r['fell'] for r in sel if r['plant'] == p)}"
                            for p in PLANTS)
            quant = " / ".join(f"{v:.2e}" for v in (np.median(rms), np.percentile(rms, 95),
                                                     rms.max())) if rms.size else "-"
            travel = (f"{min(r['travel_min'] for r in stood):.2f} … "
                      f"{max(r['travel_max'] for r in stood):.2f}") if stood else "-"
            off = sum(r["off_limits"] for r in sel)
            out.append(f"| {level} | {ctrl} | {len(sel)} | {fell} | "
                       f"{clopper_pearson_upper(fell, len(sel)):.3g} | {quant} | {force:.1f} | "
                       f"{rate:.1f} | {per} | {travel} | {off} "
                       f"(≤ {clopper_pearson_upper(off, len(sel)):.3g}) |")
    return "\n".join(out)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", type=Path, default=ROOT / "designs" / "cart_pendulum.py")
    parser.add_argument("--seeds", type=int, default=25,
                        help="seeds per plant and start (2 starts x 4 plants: 8x this paths)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "robustness.md")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    rows = run(args.design, args.seeds)
    (ROOT / "build").mkdir(exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows), ROOT / "build" / "robustness.parquet")
    controllers = PEERS + (VARIANT[0],)
    plants = "\n".join(f"- {p}: `{spec}`" for p, spec in PLANTS.items())
    noise = ", ".join(f"{k}: {v[0]} N/√s (cart), {v[1]} N·m/√s (pole)" for k, v in NOISE.items())
    text = (f"# Robustness over plants the design never saw\n\n"
            f"Measured by `python benchmarks/robustness.py --seeds {args.seeds}` on "
            f"`{args.design.relative_to(ROOT)}` ({time.perf_counter() - tic:.0f} s). "
            f"{8 * args.seeds} paths per controller and noise level: {args.seeds} seeds x 2 pole "
            f"starts (0, 0.05 rad) x 4 plants, 20 s each, common random numbers, the design's "
            f"actuator limit on every controller. A path falls when |θ| > 0.5 rad; the RMS is "
            f"over [5, 18] s of the paths that stood; a path is off the rail when the cart leaves "
            f"the design's limits.position at any time of the path.\n\nPlants (the study's plant is none of "
            f"them):\n\n{plants}\n\nNoise: {noise}.\n\nControllers: `honn` the shipped design; "
            f"`nominal` the model-based controller of the nominal model (what a user without "
            f"adaptation deploys); `model` the same on the true plant (an oracle); `lqr` the "
            f"discrete LQR peer; `honn_state` {VARIANT[2]}.\n\n{table(rows, controllers)}\n")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
