"""Where the compile time of a complete n = 8 design goes, in instructions executed by gcc.

    python benchmarks/compile_profile.py [--out benchmarks/COMPILE_PROFILE.md]

The clock on a shared machine drifts by tens of percent; the instructions the compiler proper
(``cc1``) executes for a file are the same from run to run. This counts them with valgrind's
callgrind (about 3 minutes) for the planar 8-link chain's generated C and for parts of it: the
forward dynamics alone (the reference of the compile-time target of benchmarks/run.py), an
empty file, one trivial exported function (CasADi's calling convention: 13 entry points per
function), the design without ``ideal_gains``, and the model functions' kernel alone.
Differences between rows price each part. Rows marked ``…`` price one CasADi construct against
the trivial function: an MX loop, a dense product, an LDLᵀ solve (the helpers ``ideal_gains``
needs), and an SX function with many inputs and outputs (CasADi reads and writes each entry
behind a null-pointer test). valgrind is a tool of this machine, not a Python package: without
it the script says so.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

from pjnn_sym import make_design
from pjnn_sym.aba import forward_dynamics, inverse_dynamics_kernel
from pjnn_sym.codegen import casadi_functions, emit_c, function_specs
from pjnn_sym.examples import planar_chain
from pjnn_sym.gains import gains_from_parts
from pjnn_sym.pipeline import build

HERE = Path(__file__).resolve().parent

FLAGS = ["-std=c99", "-O2"]


def cc1_instructions(source: str) -> int:
    """Instructions ``cc1`` executes for ``gcc -std=c99 -O2 -c`` of ``source`` (callgrind)."""
    cc1 = subprocess.run(["gcc", "-print-prog-name=cc1"], capture_output=True, text=True,
                         check=True).stdout.strip()
    with tempfile.TemporaryDirectory() as scratch:
        c, i = Path(scratch, "x.c"), Path(scratch, "x.i")
        c.write_text(source)
        subprocess.run(["gcc", *FLAGS, "-E", str(c), "-o", str(i)], check=True)
        run = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                              cc1, "-quiet", *FLAGS, "-fpreprocessed", str(i), "-o",
                              str(Path(scratch, "x.s"))], capture_output=True, text=True,
                             check=True)
    match = re.search(r"Collected : (\d+)", run.stderr)
    if match is None:
        raise RuntimeError("callgrind printed no instruction count:\n" + run.stderr[-2000:])
    return int(match.group(1))


def sources() -> dict[str, str]:
    """The C of every row, keyed by its label."""
    b = build(make_design("chain8", planar_chain(8)))
    functions = {fn.name(): fn for fn in casadi_functions(b, function_specs(b))}
    d = b.dynamics
    tau = ca.SX.sym("tau", d.n)
    ddq, _ = forward_dynamics(d, d.q, d.dq, tau)
    alone = ca.Function("chain8_forward_dynamics", [d.q, d.dq, tau], [ddq])
    x = ca.SX.sym("x", 8)
    model = [functions[f"chain8_{key}"] for key in ("mass_matrix", "coriolis", "gravity")]
    # the price of CasADi's constructs, each in one exported function (7x7 MX inputs, or SX)
    A, B = ca.MX.sym("A", 7, 7), ca.MX.sym("B", 7, 7)
    wide = ca.SX.sym("wide", 8, 17)  # 135 of its entries read; 112 outputs, 224 operations
    rows = {
        "empty file (CasADi's preamble)": (),
        "one trivial exported function (y = 2x, 8 entries)": (ca.Function("f", [x], [2 * x]),),
        "… one 7×7 MX sum instead (one loop)": (ca.Function("f", [A, B], [A + B]),),
        "… one 7×7 MX product instead (casadi_mtimes_dense)": (ca.Function("f", [A, B], [A @ B]),),
        "… one MX LDLᵀ solve by a 7×7 matrix instead (casadi_ldl, _ldl_solve, _ldl_trs)":
            (ca.Function("f", [A, B], [ca.solve(A, B, "ldl")]),),
        "… one SX function instead: 135 inputs, 112 outputs, 224 operations":
            (ca.Function("f", [wide], [wide[:7, :16] + wide[:7, 16] @ wide[7, :16]]),),
        "ideal_gains' linear algebra alone (gains_from_parts, one exported function)":
            (gains_from_parts(d.n - 1),),
        "forward_dynamics alone (the reference)": (alone,),
        "model kernel alone (inverse_dynamics_kernel)": (inverse_dynamics_kernel(d.robot),),
        "mass_matrix, coriolis, gravity": tuple(model),
        "complete design without ideal_gains": (*model, functions["chain8_forward_dynamics"]),
        "complete design (every generated function)": tuple(functions.values()),
    }
    return {label: emit_c("profile", fns, "")[0] for label, fns in rows.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "COMPILE_PROFILE.md"))
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("compile_profile: valgrind is not installed; nothing measured", file=sys.stderr)
        return 1
    counts = {label: cc1_instructions(text) for label, text in sources().items()}
    reference = counts["forward_dynamics alone (the reference)"]
    lines = ["# Compile profile of the planar 8-link chain", "",
             "Written by `python benchmarks/compile_profile.py`: instructions executed by gcc's "
             f"`cc1` for `gcc {' '.join(FLAGS)} -c` (valgrind callgrind; deterministic), "
             f"{subprocess.run(['gcc', '--version'], capture_output=True, text=True).stdout.splitlines()[0]}, "
             f"CasADi {ca.__version__}.", "",
             "| C file | cc1 instructions | / forward_dynamics alone |", "|---|---|---|"]
    lines += [f"| {label} | {count / 1e6:.0f} M | {count / reference:.2f}× |"
              for label, count in counts.items()]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
