"""Every controller tuned for its best pole RMS within one shared effort budget (cart-pendulum).

Each controller has its own knobs, swept on the tracking study's plant and noise (the ``make demo``
study: cart +20 %, pole +15 %, half-length -5 %), on the same paths:

- HONN (``honn``): the passive reference model's poles ``p`` (the plan's ``k1 = p², k2 = 2p``)
  and, at p = 8, the robust term's ``k2`` and the generator law's ``Γ_v``;
- the model-based controllers of the nominal model (``nominal``) and of the true plant (``model``,
  an oracle): the same poles ``p`` (their only knob: (23) with (26)-(27) and ``v*``);
- the discrete LQR peer (``lqr``): the weights on the pole angle, the cart position, the
  velocities and the effort.

The budgets are declared before the sweep: peak |F| <= 20 N (the design's actuator limit, which
clips every controller, so only the force rate binds) with force-rate RMS <= 100 N/s, and a
gentler peak |F| <= 10 N with force-rate RMS <= 50 N/s. A tuning is within a budget when every
path stood and its peak force and median force-rate RMS are within it. The sweep picks each
controller's best tuning on seeds 0-9; the table of the best reports those tunings measured
again on held-out seeds 100-109. The pole starts 0 and 0.05 rad are measured apart (their rows
differ in the start transient).

Writes ``docs/pareto.md`` and ``docs/pareto.png``. Run: ``python benchmarks/pareto.py
[--seeds 10]`` (about 10 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

from pjnn_sym import make_design
from pjnn_sym.pipeline import build
from pjnn_sym.study import LQR_PEER_WEIGHTS, Scenario, parse_mismatch, run_study

ROOT = Path(__file__).resolve().parents[1]

MISMATCH = "cart.mass=+20%,pole.mass=+15%,pole.length=-5%"
STARTS = (0.0, 0.05)
POLES = (5.0, 8.0, 10.0, 12.0, 14.0, 16.0, 20.0, 24.0, 32.0)  # 1/s: (45)'s poles at -p, -p
HELD_OUT = 100  # first seed of the re-measurement of the best tunings
# k2 = 6000 is near the largest the design step accepts at dt = 1 ms (the k2 loop's mode
# 0.2/dt); 1e4 is refused (its mode is 272 1/s)
HONN_EXTRA = ({"k2": 1000.0}, {"k2": 6000.0}, {"gamma": {"v": 3e3}}, {"gamma": {"v": 3e4}})
LQR_SWEEP = tuple({"q_b": q_b, "effort": r, "q_a": q_a, "dq": dq}
                  for q_b in (1e3, 1e4, 1e5, 1e6) for r in (0.01, 0.1, 1.0)
                  for q_a in (10.0, 100.0, 1000.0) for dq in (1.0, 10.0))
BUDGETS = {"20 N, 100 N/s": (20.0, 100.0), "10 N, 50 N/s": (10.0, 50.0)}
COLOURS = {"honn": "C0", "nominal": "C1", "model": "C2", "lqr": "C3"}


def _cart_module():
    spec = importlib.util.spec_from_file_location("cart_pendulum",
                                                  ROOT / "designs" / "cart_pendulum.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _design(cp, pole: float, changes: dict | None = None):
    controller = dict(cp.CONTROLLER)
    for key, value in (changes or {}).items():
        controller[key] = dict(controller[key], **value) if key == "gamma" else value
    plan = dict(cp.PLAN, k1=pole * pole, k2=2.0 * pole)
    return make_design("cart_pendulum", cp.cart_pendulum_robot(), lqr=cp.LQR, plan=plan,
                       controller=controller, limits=cp.LIMITS)


def _measure(b, robot, controllers, seeds, lqr_weights=None, first_seed=0, starts=STARTS):
    """Per controller and start: (fell, mean RMS of the stood paths, peak force, median
    force-rate RMS)."""
    out = {}
    for start in starts:
        scenario = Scenario(mismatch=parse_mismatch(MISMATCH, robot), seeds=seeds,
                            starts=(start,), controllers=controllers, lqr_weights=lqr_weights,
                            first_seed=first_seed)
        for key, m in run_study(b, scenario, progress=False).metrics.items():
            s = m.summary()
            out[(key, start)] = (s["fell"], s["rms_mean"], s["peak_force"], s["force_rate"])
    return out


def sweep(seeds: int) -> tuple[list[dict], dict]:
    """Every tuning's rows, and how to re-run each tuning (for the held-out measurement)."""
    cp = _cart_module()
    rows, runs = [], {}

    def keep(tuning, results, rerun):
        runs[tuning] = rerun
        for (key, start), (fell, rms, force, rate) in results.items():
            rows.append(dict(controller=key, tuning=tuning, start=start, fell=fell, rms=rms,
                             force=force, rate=rate))
        print(tuning, {k: f"{v[1]:.3g}" for k, v in results.items()}, flush=True)

    robot = cp.cart_pendulum_robot()
    for pole in POLES:
        b = build(_design(cp, pole))
        keep(f"p = {pole:g}", _measure(b, robot, ("honn", "nominal", "model"), seeds),
             (b, None))
    for changes in HONN_EXTRA:
        b = build(_design(cp, 8.0, changes))
        text = ", ".join(f"{k} = {v:g}" if k != "gamma" else f"Γ_v = {v['v']:g}"
                         for k, v in changes.items())
        keep(f"p = 8, {text}", _measure(b, robot, ("honn",), seeds), (b, None))
    b = build(_design(cp, 8.0))
    for weights in LQR_SWEEP:
        w = dict(LQR_PEER_WEIGHTS, **weights)
        tuning = (f"q_b = {w['q_b']:g}, q_a = {w['q_a']:g}, dq = {w['dq']:g}, "
                  f"R = {w['effort']:g}")
        keep(tuning, _measure(b, robot, ("lqr",), seeds, lqr_weights=w), (b, w))
    return rows, runs


def held_out(rows, runs, seeds: int) -> dict:
    """The best tuning of each controller, budget and start, measured on seeds HELD_OUT…"""
    out = {}
    for name, budget in BUDGETS.items():
        for start in STARTS:
            for key in COLOURS:
                best = best_within(rows, key, start, budget)
                if best is None:
                    continue
                b, weights = runs[best["tuning"]]
                fell, rms, force, rate = _measure(b, b.design.robot, (key,), seeds, weights,
                                                  HELD_OUT, (start,))[(key, start)]
                out[(name, start, key)] = dict(best, fell=fell, rms=rms, force=force,
                                               rate=rate)
    return out


def best_within(rows, controller, start, budget):
    force, rate = budget
    ok = [r for r in rows if r["controller"] == controller and r["start"] == start
          and r["fell"] == 0 and r["force"] <= force + 1e-9 and r["rate"] <= rate]
    return min(ok, key=lambda r: r["rms"]) if ok else None


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), sharey="row")
    for i, start in enumerate(STARTS):
        for j, (field, label) in enumerate((("force", "peak |F| (N)"),
                                            ("rate", "force-rate RMS, median (N/s)"))):
            ax = axes[i, j]
            for key, colour in COLOURS.items():
                pts = [r for r in rows if r["controller"] == key and r["start"] == start
                       and r["fell"] == 0]
                ax.scatter([r[field] for r in pts], [r["rms"] for r in pts], color=colour,
                           label=key, s=22)
                best = best_within(rows, key, start, BUDGETS["20 N, 100 N/s"])
                if best is not None:
                    ax.scatter([best[field]], [best["rms"]], color=colour, s=120,
                               facecolors="none", linewidths=1.5)
            for name, (force, rate) in BUDGETS.items():
                ax.axvline(force if field == "force" else rate, color="0.6", ls=":", lw=1)
            ax.set_yscale("log")
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(label)
            ax.set_ylabel("pole RMS over [5, 18] s (rad)")
            ax.set_title(f"pole start {start:g} rad", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Each controller's tunings (circled: best within 20 N, 100 N/s; dotted: the "
                 "budgets)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "pareto.md")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    rows, runs = sweep(args.seeds)
    plot(rows, args.out.with_suffix(".png"))
    again = held_out(rows, runs, args.seeds)
    lines = ["| budget | start (rad) | controller | best tuning (seeds 0-9) | pole RMS, held-out "
             "(rad) | peak |F| (N) | force-rate RMS (N/s) | fell (held-out) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, budget in BUDGETS.items():
        for start in STARTS:
            for key in COLOURS:
                r = again.get((name, start, key))
                lines.append(f"| {name} | {start:g} | {key} | " + (
                    f"{r['tuning']} | {r['rms']:.2e} | {r['force']:.1f} | {r['rate']:.1f} | "
                    f"{r['fell']} |" if r else "none within the budget | - | - | - | - |"))
    every = ["| controller | tuning | start | fell | pole RMS (rad) | peak |F| (N) | "
             "force-rate RMS (N/s) |", "|---|---|---|---|---|---|---|"]
    every += [f"| {r['controller']} | {r['tuning']} | {r['start']:g} | {r['fell']} | "
              f"{r['rms']:.2e} | {r['force']:.1f} | {r['rate']:.1f} |" for r in rows]
    text = (f"# Peers tuned fairly: best pole RMS within a shared effort budget\n\n"
            f"Measured by `python benchmarks/pareto.py --seeds {args.seeds}` "
            f"({time.perf_counter() - tic:.0f} s): {args.seeds} paths per tuning and start "
            f"(seeds 0-{args.seeds - 1}; the best re-measured on seeds {HELD_OUT}-"
            f"{HELD_OUT + args.seeds - 1}), the "
            f"tracking study's plant (`{MISMATCH}`) and noise, 20 s, RMS over [5, 18] s (mean over "
            f"the paths), peak |F| over the whole run, force-rate RMS median over the paths. "
            f"{__doc__.split(chr(10) + chr(10), 1)[1].split('Writes')[0].strip()}\n\n"
            f"![Pareto](pareto.png)\n\n## Best within each budget\n\n" + "\n".join(lines) +
            "\n\n## Every tuning\n\n" + "\n".join(every) + "\n")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
