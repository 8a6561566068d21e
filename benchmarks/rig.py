"""The cart-pendulum behind a real actuator: the shipped HONN controller against itself with its
adaptation off and against the LQR peer with the same bumpless start, in the same runs.

Every controller runs on the compiled runner (the HONN as generated; the same HONN with its
adaptation off and the LQR peer, their CasADi functions emitted beside the same plant), behind the design's encoders and its velocity estimator
(the LQR peer reads the same estimate), on the same increments, plants and rig:

* **the certificate's envelope** (the design's box of plants, 1x and 2x its noise, the rig
  of ``designs/cart_pendulum.py``: 20 ms lag, 1 N + 1 N·s/m cart friction, two periods of delay);
* **a lag sweep** on the nominal plant and the unseen plant U2 of docs/robustness.md at 2x the
  design's noise, the rest of the rig as certified;
* **ten times the design's noise** on the four unseen plants of docs/robustness.md (the rail).

Writes ``docs/rig.md``. Run: ``python benchmarks/rig.py [--paths 60]`` (about 5 minutes on 2
cores with the defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from robustness import PLANTS

from pjnn_sym import codegen, ledger, runner
from pjnn_sym.campaign import CampaignSpec, clopper_pearson_upper, setup
from pjnn_sym.certify import _run, measurement_of
from pjnn_sym.controller import design_controller
from pjnn_sym.peers import infinite_horizon_lqr
from pjnn_sym.pipeline import build
from pjnn_sym.requirements import quantile_upper_bound
from pjnn_sym.study import lqr_peer_weights
from pjnn_sym.workflow import load_design

ROOT = Path(__file__).resolve().parents[1]
LAGS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)  # s
SEED = 5  # paths neither the certificate (seed 1) nor the supervisor's sweep (seed 3) ran


def programs(b):
    """``{name: (program, xc0 of the start)}`` for the HONN controller, the same controller with
    its adaptation off (every Γ = 1e-6: the fitted weights, fixed), the same without its rail
    supervisor, and the LQR peer."""
    measurement = measurement_of(b)
    honn = runner.artefact_program(codegen.generate(b), b, measurement)
    config = b.design.controller
    fixed = design_controller(b.design, b.mechanics, b.reference, dataclasses.replace(
        config, gamma={key: 1e-6 for key in config.gamma}))
    frozen = runner.program(fixed.step, b.plant_step_p, label="honn, adaptation off",
                            measurement=measurement, estimator=b.estimator.step)
    bare = design_controller(b.design, b.mechanics, b.reference, dataclasses.replace(
        config, outer_loop=dict(config.outer_loop, rail=None)))
    unguarded = runner.program(bare.step, b.plant_step_p, label="honn, no rail supervisor",
                               measurement=measurement, estimator=b.estimator.step)
    peer = infinite_horizon_lqr(b, *lqr_peer_weights(b.dynamics.n))
    lqr = runner.program(peer.step, b.plant_step_p, label="lqr peer", measurement=measurement,
                         estimator=b.estimator.step)
    return {"honn": (honn, b.controller.start_state),
            "honn, adaptation off": (frozen, fixed.start_state),
            "honn, no rail supervisor": (unguarded, bare.start_state),
            "lqr": (lqr, peer.start_state)}


def run(b, progs, spec):
    """Per controller and point: (fails, paths, RMS of the paths that stood, cart travel)."""
    out = {}
    for key, (prog, start) in progs.items():
        s = setup(b, spec)
        s = dataclasses.replace(s, xc0=np.asarray(start(s.x0), dtype=float).ravel())
        results = _run(prog, s, spec, "threads", None, False, key)
        rows = []
        for point, mismatch, scale in spec.points():
            r = results[point]
            fell = r["metrics"][:, 0] > 0.5
            left = (r["min"][:, 0] < -1.5) | (r["max"][:, 0] > 1.5)
            rms = np.where(fell, np.inf, r["metrics"][:, 2])
            rows.append((mismatch, scale, int((fell | left).sum()), int(fell.sum()),
                         int(left.sum()), spec.paths, rms, float(np.nanmin(r["min"][:, 0])),
                         float(np.nanmax(r["max"][:, 0]))))
        out[key] = rows
    return out


def _fmt(v, digits=3):
    return "–" if v is None or not np.isfinite(v) else f"{v:.{digits}g}"


def summary(rows):
    """Over the points: fails/paths, the worst point's sample p95 of the RMS and its bound."""
    fails = sum(r[2] for r in rows)
    paths = sum(r[5] for r in rows)
    p95 = max(float(np.percentile(r[6], 95)) if np.isfinite(np.percentile(r[6], 95)) else np.inf
              for r in rows)
    bound = max(quantile_upper_bound(r[6])[0] for r in rows)
    travel = (min(r[7] for r in rows), max(r[8] for r in rows))
    return fails, paths, p95, bound, travel


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--paths", type=int, default=60)
    parser.add_argument("--out", default=str(ROOT / "docs" / "rig.md"))
    args = parser.parse_args(argv)
    start = time.time()
    design = load_design(ROOT / "designs" / "cart_pendulum.py")
    b = build(design, ledger.load(ROOT / "generated" / "cart_pendulum"))
    env, req = design.envelope, design.requirements
    progs = programs(b)
    base = CampaignSpec(paths=args.paths, mismatch=env.mismatch, noise_scale=env.noise_scale,
                        seed=SEED, t_end=20.0, window=(5.0, 18.0), start=env.start, rig=env.rig)
    lines = ["# The cart-pendulum behind a real actuator", "",
             f"Measured by `python benchmarks/rig.py --paths {args.paths}` ({{seconds}} s). "
             "Every controller runs the compiled runner behind the design's encoders and its "
             "velocity estimator (the LQR peer reads the same estimate), all started bumplessly "
             "from the rig at rest, on the same plants, increments (seed 5: paths neither the "
             "certificate (seed 1) nor the sweep that chose the rail supervisor (seed 3, "
             "docs/rail.md) ran) and rig. HONN: the shipped design (Γ = 1e4 on (36), Γ_v = "
             "1e2 on (50), designs/cart_pendulum.py); HONN with its adaptation off: the same "
             "controller with every Γ = 1e-6, its fitted weights fixed; LQR peer: weights "
             "diag(100, 1e4, 10, 10), R = 0.01, the DARE "
             "gain of the zero-order-hold model (docs/study.md). All are clipped at the same "
             "20 N. 20 s per path; RMS of the pole over [5, 18] s; a path fails when the pole "
             "passes 0.5 rad or the cart leaves its ±1.5 m rail; the RMS bound is the 95 % "
             "upper confidence bound of the p95 (an order statistic, a failed path counting "
             "as infinite).", ""]
    # the certificate's envelope
    result = run(b, progs, base)
    lines += ["## The certificate's envelope", "",
              f"The rig: {env.rig.describe(design.robot)}; {len(base.mismatch)} plants "
              f"({env.box}) × noise {', '.join(f'{s:g}' for s in base.noise_scale)}; "
              f"{args.paths} paths per point.", "",
              "| controller | failed / paths | P(fail) ≤ (95 %) | worst point's RMS p95 (rad) | "
              "its bound | cart travel (m) |", "|---|---|---|---|---|---|"]
    for key, rows in result.items():
        fails, paths, p95, bound, travel = summary(rows)
        lines.append(f"| {key} | {fails} / {paths} | {_fmt(clopper_pearson_upper(fails, paths))} | "
                     f"{_fmt(p95)} | {_fmt(bound)} | {travel[0]:.3g} … {travel[1]:.3g} |")
    lines += [""]
    # lag sweep
    lines += ["## Actuator lag", "",
              "Nominal plant and the unseen plant U2 (`" + PLANTS["U2"] + "`), 2x the design's "
              "noise, the rest of the rig as certified; the same paths at every lag.", "",
              "| lag (ms) | " + " | ".join(f"{k} failed | {k} RMS p95" for k in progs) + " |",
              "|---|" + "---|---|" * len(progs)]
    for lag in LAGS:
        spec = dataclasses.replace(base, mismatch=("nominal", PLANTS["U2"]), noise_scale=(2.0,),
                                   rig=dataclasses.replace(env.rig, lag=(lag,)))
        result = run(b, progs, spec)
        cells = []
        for key in progs:
            fails, paths, p95, _, _ = summary(result[key])
            cells += [f"{fails} / {paths}", _fmt(p95)]
        lines.append(f"| {lag * 1e3:g} | " + " | ".join(cells) + " |")
        print(f"lag {lag}: {cells}", flush=True)
    lines += [""]
    # ten times the noise on the unseen plants: the rail
    spec = dataclasses.replace(base, mismatch=tuple(PLANTS.values()), noise_scale=(10.0,))
    lines += ["## Ten times the noise", "",
              "The four unseen plants of docs/robustness.md at 10x the design's noise, on the "
              "certified rig and on an ideal actuator (no lag, no friction, one period of "
              "delay); the same increments in both.", ""]
    ideal = dataclasses.replace(env.rig, lag=(0.0,) * len(env.rig.lag), delay=1,
                                viscous=(0.0,) * len(env.rig.viscous),
                                coulomb=(0.0,) * len(env.rig.coulomb))
    for label, rig in (("the certified rig", env.rig), ("an ideal actuator", ideal)):
        result = run(b, progs, dataclasses.replace(spec, rig=rig))
        lines += [f"On {label}:", "",
                  "| controller | failed / paths | P(fail) ≤ (95 %) | fell | left the rail | "
                  "RMS p95 of the paths that stood (rad) | cart travel (m) |",
                  "|---|---|---|---|---|---|---|"]
        for key, rows in result.items():
            fails, paths, _, _, travel = summary(rows)
            stood = np.concatenate([r[6] for r in rows])
            stood = stood[np.isfinite(stood)]
            lines.append(f"| {key} | {fails} / {paths} | "
                         f"{_fmt(clopper_pearson_upper(fails, paths))} | "
                         f"{sum(r[3] for r in rows)} | {sum(r[4] for r in rows)} | "
                         f"{_fmt(float(np.percentile(stood, 95)) if stood.size else None)} | "
                         f"{travel[0]:.3g} … {travel[1]:.3g} |")
        lines += [""]
    lines += ["HONN: the shipped design, with its rail supervisor (`controller.outer_loop.rail`"
              ": leans up to 0.4 rad, reaction 0.5 s, band 0.2 m, margin 0.05 m; docs/rail.md, "
              "\"The rail as a constraint\"); HONN, no rail supervisor: the same without it. The "
              "tunings are not equal: HONN's adaptation gains and its supervisor were chosen "
              "behind this rig (the supervisor on seed-3 paths), while the LQR peer keeps its "
              "ideal-actuator weights and has no supervisor.", ""]
    text = "\n".join(lines).replace("{seconds}", f"{time.time() - start:.0f}")
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
