"""How far the offline numbers move between code paths of numpy and OpenBLAS on this machine,
with and without the record of numbers (pjnn_sym.ledger): benchmarks/REPRODUCIBILITY.md.

For every shipped design and every code path (numpy's SIMD dispatch disabled, OpenBLAS forced
onto other kernels, both), a child process builds the design twice: without a record (what a
fresh folder gets: how many rounded values differ from the committed ones, and by how much
relative to their array's largest magnitude) and with the committed record (the largest miss
of a recomputed value, in units of its last kept digit, and whether every array was kept).
Run: ``python benchmarks/reproducibility.py [--designs a,b] [--out FILE]`` (about 5 minutes on
2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = ("cart_pendulum", "cart_pendulum_paper", "gantry_pendulum", "pendubot", "rail_arm",
           "three_link_arm")

CHILD = r"""
import json, sys
from pathlib import Path
import numpy as np
from pjnn_sym import ledger
from pjnn_sym.pipeline import build
from pjnn_sym.workflow import load_design

root, name = Path(sys.argv[1]), sys.argv[2]
record = ledger.load(root / "generated" / name)
design = load_design(root / "designs" / f"{name}.py")
fresh = build(design)
flips = worst = total = 0
for key, value in fresh.numbers.items():
    committed = record[key]
    total += value.size
    if committed.shape != value.shape:
        flips += value.size
        continue
    peak = float(np.max(np.abs(committed))) or 1.0
    differ = value != committed
    flips += int(differ.sum())
    if differ.any():
        worst = max(worst, float(np.max(np.abs(value - committed)[differ])) / peak)
kept = build(design, record)
print(json.dumps({"values": total, "flips": flips, "worst_relative": worst,
                  "margin": max(kept.numbers_margin.values(), default=0.0),
                  "changed": list(kept.numbers_changed)}))
"""


def code_paths() -> dict:
    """Name -> environment overrides: the machine's default and the forced paths."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    active = " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))
    paths = {"default": {}}
    if active:
        paths["numpy baseline"] = {"NPY_DISABLE_CPU_FEATURES": active}
    if platform.machine().lower() in ("x86_64", "amd64"):
        for core in ("Prescott", "Sandybridge", "Haswell"):
            paths[f"OpenBLAS {core}"] = {"OPENBLAS_CORETYPE": core}
        if active:
            paths["numpy baseline + OpenBLAS Prescott"] = {"NPY_DISABLE_CPU_FEATURES": active,
                                                           "OPENBLAS_CORETYPE": "Prescott"}
    elif platform.machine().lower() in ("aarch64", "arm64"):
        paths["OpenBLAS ARMV8"] = {"OPENBLAS_CORETYPE": "ARMV8"}
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", default=",".join(DESIGNS))
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "REPRODUCIBILITY.md"))
    args = parser.parse_args()
    start = time.perf_counter()
    rows = []
    for name in args.designs.split(","):
        for label, change in code_paths().items():
            env = dict(os.environ, **change)
            child = subprocess.run([sys.executable, "-c", CHILD, str(ROOT), name], env=env,
                                   capture_output=True, text=True, check=True)
            result = json.loads(child.stdout.strip().splitlines()[-1])
            rows.append((name, label, result))
            print(name, label, result, flush=True)
    lines = [
        "# The offline numbers on other code paths",
        "",
        "Written by `python benchmarks/reproducibility.py` (method in its docstring) on "
        f"{platform.machine()}, {os.cpu_count()} cores, in {time.perf_counter() - start:.0f} s. "
        "Without a record: the rounded values of "
        "a fresh build that differ from the committed `numbers.json`, and the largest "
        "difference relative to its array's largest magnitude. With the record: the largest miss of a recomputed (unrounded) value from the "
        "recorded one in units of its last kept digit (at most 0.5 plus what the code path moved; the tolerance "
        "is 1), and the arrays recomputed (none means every file keeps its bytes).",
        "",
        "| design | code path | values | differ without the record | largest difference "
        "/ array peak | largest miss with the record (units) | arrays recomputed |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, label, r in rows:
        lines.append(f"| {name} | {label} | {r['values']} | {r['flips']} | "
                     f"{r['worst_relative']:.3g} | {r['margin']:.3g} | "
                     f"{len(r['changed']) or 'none'} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
