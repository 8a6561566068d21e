"""pjnn_sym benchmarks, side by side with the peers, in one run: writes benchmarks/RESULTS.md.

    python benchmarks/run.py [--quick] [--out benchmarks/RESULTS.md] [--work build/benchmarks]

``--quick`` (under 3 minutes here) uses fewer repeats, shorter timing loops and fewer chain
lengths; the full run is what RESULTS.md in the repository shows. Every figure is the median of
repeated runs with its range (min–max); every comparison is a ratio measured in this run,
what it compares timed in turn. The tables give ratios of medians; the targets take the ratio
of minima (deterministic work: the least disturbed run estimates it, as timeit's documentation
advises), with the ratio of medians beside it. Timed asserts belong here, not in the tests (the machines are noisy): the targets of
the toolchain's speed are printed with PASS/FAIL beside the measured ratio.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import casadi as ca
import numpy as np

from dynamics_peers import cart_numpy_loop, pinocchio_harness, sympy_lagrange_seconds
from harness import (calibration_function, compile_program, function_harness, operation_count,
                     run_ns, SETS)

from pjnn_sym import make_design
from pjnn_sym.aba import forward_dynamics, forward_dynamics_candidates, model_functions
from pjnn_sym.codegen import emit_c, generate
from pjnn_sym.dynamics import derive
from pjnn_sym.examples import planar_chain
from pjnn_sym.lqr import Q_bar, care, reference_model, riccati_at
from pjnn_sym.partition import partition
from pjnn_sym.pipeline import build
from pjnn_sym.workflow import load_design

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Settings:
    repeats: int
    calls: int
    chains: tuple
    sympy_timeout: float
    sympy_runs: int  # where one takes under 10 s (one run above)
    loop_steps: int
    numpy_steps: int
    python_seeds: int


FULL = Settings(repeats=7, calls=1_000_000, chains=(2, 3, 4, 5, 6, 8), sympy_timeout=120.0,
                sympy_runs=3, loop_steps=1_000_000, numpy_steps=4000, python_seeds=8)
QUICK = Settings(repeats=3, calls=200_000, chains=(2, 4, 6, 8), sympy_timeout=30.0,
                 sympy_runs=1, loop_steps=200_000, numpy_steps=1000, python_seeds=4)


def spread(values) -> tuple[float, float, float]:
    values = np.asarray(values, dtype=float)
    return float(np.median(values)), float(values.min()), float(values.max())


def fmt(values, unit: str, scale: float = 1.0, digits: int = 3) -> str:
    mid, lo, hi = (v * scale for v in spread(values))
    return f"{mid:.{digits}g} {unit} ({lo:.{digits}g}–{hi:.{digits}g})"


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def machine() -> list[str]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()
    packages = []
    for name in ("casadi", "numpy", "scipy", "sympy", "pin", "yourdfpy"):
        try:
            packages.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            packages.append(f"{name} (not installed)")
    return [f"- CPU: {cpu}, {os.cpu_count()} cores (every figure is single-threaded)",
            f"- Python {platform.python_version()}, {gcc[0] if gcc else 'gcc ?'}, C at "
            "`-std=c99 -O2`, C++ at `-std=c++17 -O2 -DNDEBUG`",
            "- " + ", ".join(packages)]


def chain_functions(robot, d):
    """q̈ of a chain three ways: the generated choice and both candidates."""
    candidates = forward_dynamics_candidates(d)
    tau = ca.SX.sym("tau", robot.n)
    chosen, method = forward_dynamics(d, d.q, d.dq, tau)
    fns = {key: ca.Function(f"{robot.name}_{key}", [d.q, d.dq, tau], [fn(d.q, d.dq, tau)])
           for key, fn in (("ldl", candidates["ldl"]), ("aba", candidates["aba"]))}
    fns = {"forward_dynamics": ca.Function(f"{robot.name}_forward_dynamics",
                                           [d.q, d.dq, tau], [chosen]), **fns}
    return fns, method


def compared(slow, fast) -> str:
    """``slow / fast`` of two timed samples as the ratio of minima (the least disturbed runs of
    deterministic work), with the ratio of medians in brackets: ``"9.2× (medians 8.7×)"``."""
    by_minimum = float(np.min(slow) / np.min(fast))
    by_median = float(np.median(slow) / np.median(fast))
    digits = 2 if by_minimum < 10 else 0
    return f"{by_minimum:.{digits}f}× (medians {by_median:.{digits}f}×)"


def symbolic_stages(robot, repeats: int, t_derive: list, t_part: list) -> None:
    """Append ``repeats`` timings (s) of :func:`derive` and :func:`partition` of ``robot``.

    CPU time, as the sympy peer measures itself: single-threaded work, and a shared machine's
    slow spells (other tenants) count less than on the wall clock; the garbage collector off
    while timing, as timeit does (and the sympy script). Not gc.collect() before each run: its
    walk over every Python object leaves the caches cold, and a 5 ms derivation then takes 11 %
    longer (median of 30 interleaved runs)."""
    for _ in range(repeats):
        gc.disable()
        start = time.process_time()
        dynamics = derive(robot)
        t_derive.append(time.process_time() - start)
        start = time.process_time()
        partition(dynamics)
        t_part.append(time.process_time() - start)
        gc.enable()


def derivation(s: Settings, work: Path) -> tuple[list[str], dict]:
    rows = ["| n | robot → M, C, g | + partition | + code generation | + compile (gcc -O2) | "
            "sympy LagrangesMethod | sympy / (M, C, g + partition): ratio of minima | "
            "ratio of medians |",
            "|---|---|---|---|---|---|---|---|"]
    result = {}
    for n in s.chains:
        robot = planar_chain(n)
        t_derive, t_part, t_code, t_comp = [], [], [], []
        folder = work / f"derive{n}"
        folder.mkdir(parents=True, exist_ok=True)
        derive(robot)  # warm-up: the per-joint-type link function is built once per process
        # the peer in fresh interpreters, 3 runs (--quick: 1) where one takes seconds, 1 where it
        # takes most of a minute (n = 8); ours before and after each of its runs, so that both sample the
        # same stretch of time on a machine whose speed drifts over seconds
        symbolic_stages(robot, s.repeats, t_derive, t_part)
        runs = []
        while len(runs) < s.sympy_runs and (not runs or (runs[-1] is not None
                                                        and runs[-1] < 10.0)):
            runs.append(sympy_lagrange_seconds(n, s.sympy_timeout))
            symbolic_stages(robot, s.repeats, t_derive, t_part)
        d = derive(robot)
        for _ in range(s.repeats):
            start = time.process_time()
            tau = ca.SX.sym("tau", n)
            ddq, _ = forward_dynamics(d, d.q, d.dq, tau)
            model, _ = model_functions(d, f"c{n}")  # as codegen.py
            fns = (*model.values(),
                   ca.Function(f"c{n}_forward_dynamics", [d.q, d.dq, tau], [ca.cse(ddq)]))
            source, _ = emit_c(f"c{n}", fns, "")
            t_code.append(time.process_time() - start)
            (folder / f"c{n}.c").write_text(source)
            t_comp.append(compile_seconds(folder / f"c{n}.c"))
        ours = np.add(t_derive, t_part)  # M, C, g + partition, run by run
        timed_out = None in runs  # then the timeout bounds sympy's time from below
        peer = [s.sympy_timeout] if timed_out else runs
        shown = (f"timeout > {s.sympy_timeout:g} s" if timed_out else
                 fmt(runs, "s") if len(runs) > 1 else f"{runs[0]:.3g} s (1 run)")
        by_minimum = float(np.min(peer) / np.min(ours))
        by_median = float(np.median(peer) / np.median(ours))
        bound = "> " if timed_out else ""
        rows.append(f"| {n} | {fmt(t_derive, 'ms', 1e3)} | {fmt(t_part, 'ms', 1e3)} | "
                    f"{fmt(t_code, 'ms', 1e3)} | {fmt(t_comp, 's')} | {shown} | "
                    f"{bound}{by_minimum:.0f}× | {bound}{by_median:.0f}× |")
        result[n] = (by_minimum, by_median, timed_out)
    return rows, result


def _state_inputs(n: int, rng) -> list[np.ndarray]:
    return [rng.uniform(-np.pi, np.pi, (SETS, n)), rng.normal(size=(SETS, n)),
            rng.normal(size=(SETS, n))]


def _python_us(fn: ca.Function, inputs: list[np.ndarray], calls: int) -> float:
    """µs per call of a CasADi Function from Python with numpy inputs (varied every call)."""
    sets = [[x[k] for x in inputs] for k in range(SETS)]
    start = time.perf_counter()
    for k in range(calls):
        fn(*sets[k % SETS])
    return 1e6 * (time.perf_counter() - start) / calls


def evaluation(s: Settings, work: Path) -> tuple[list[str], dict]:
    rng = np.random.default_rng(1)
    calib, calib_ops = calibration_function()
    exe = function_harness(work / "calibration", calib, [rng.normal(size=(SETS, 32))])
    calib_ns = [run_ns(exe, s.calls) for _ in range(s.repeats)]
    ns_per_op = float(np.median(calib_ns)) / calib_ops
    pin = pinocchio_harness(work / "pinocchio")
    lines = [f"Calibration kernel: CasADi's C of `y = A x + 1` for a fixed dense 32×32 `A` "
             f"({calib_ops} operations): {fmt(calib_ns, 'ns')} per call, so "
             f"**{ns_per_op:.3g} ns per operation**; the floor of a function is its operation "
             "count (arithmetic and elementary functions of its SX form) times that.", "",
             "| n | generated forward_dynamics (method) | LDLᵀ of the Lagrangian M | "
             "articulated-body (ours) | same Function from Python | Pinocchio C++ aba | "
             "operations → floor | generated / floor | Pinocchio / generated |",
             "|---|---|---|---|---|---|---|---|---|"]
    result = {"ns_per_op": ns_per_op}
    for n in s.chains:
        robot = planar_chain(n)
        d = derive(robot)
        fns, method = chain_functions(robot, d)
        inputs = _state_inputs(n, rng)
        harnesses = {key: function_harness(work / f"eval{n}_{key}", fn, inputs)
                     for key, fn in fns.items()}
        measured = {key: [] for key in fns}
        python, pin_ns = [], None if pin is None else []
        for _ in range(s.repeats):  # interleaved: a slow spell of the machine hits every column
            for key, harness in harnesses.items():
                measured[key].append(run_ns(harness, s.calls))
            python.append(_python_us(fns["forward_dynamics"], inputs, max(2000, s.calls // 100)))
            if pin is not None:
                pin_ns.append(float(subprocess.run([str(pin), str(n), str(s.calls)],
                                                   capture_output=True, text=True,
                                                   check=True).stdout.split()[0]))
        ops = operation_count(fns["forward_dynamics"])
        ours = float(np.median(measured["forward_dynamics"]))
        floor = ops * ns_per_op
        rows_pin = "not built" if pin_ns is None else fmt(pin_ns, "ns")
        ratio_pin = "—" if pin_ns is None else f"{np.median(pin_ns) / ours:.2g}×"
        lines.append(f"| {n} | {fmt(measured['forward_dynamics'], 'ns')} ({method}) | "
                     f"{fmt(measured['ldl'], 'ns')} | {fmt(measured['aba'], 'ns')} | "
                     f"{fmt(python, 'µs')} | {rows_pin} | {ops} → {floor:.3g} ns | "
                     f"{ours / floor:.2g}× | {ratio_pin} |")
        result[n] = dict(ours=measured["forward_dynamics"], aba=measured["aba"], pin=pin_ns)
    lines += ["", "What the recursive model functions cost when run (the price of their smaller C; "
              "ns per call):", "",
              "| n | mass_matrix: closed form | recursive | coriolis: closed form | recursive | "
              "gravity: closed form | recursive |", "|---|---|---|---|---|---|---|"]
    for n in (4, 8):
        d = derive(planar_chain(n))
        inputs = _state_inputs(n, rng)[:2]
        cells = []
        for key in ("mass_matrix", "coriolis", "gravity"):
            for method in ("closed_form", "recursive"):
                fn = model_functions(d, f"m{n}_{method}", method)[0][key]
                harness = function_harness(work / f"model{n}_{method}_{key}", fn,
                                           inputs[:fn.n_in()])
                cells.append(fmt([run_ns(harness, s.calls // 10) for _ in range(s.repeats)],
                                 "ns"))
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    b = build(load_design(HERE.parent / "designs" / "cart_pendulum.py"))
    step = b.controller.step
    c = b.controller
    xc = c.xc0 + np.zeros((SETS, c.nxc))
    xc[:, :6] += rng.normal(0, [0.05, 0.05, 0.05, 0.05, 0.01, 0.03], (SETS, 6))
    x = np.column_stack([rng.uniform(0, 1, SETS), rng.normal(0, 0.05, SETS),
                         rng.normal(0, 0.2, SETS), rng.normal(0, 0.2, SETS)])
    t = rng.uniform(0, 20, (SETS, 1))
    harness = function_harness(work / "controller_step", step, [xc, x, t])
    ctrl, python, calib_step = [], [], []
    for _ in range(s.repeats):  # interleaved with its floor's calibration and the Python call
        calib_step.append(run_ns(exe, s.calls))
        ctrl.append(run_ns(harness, s.calls))
        python.append(_python_us(step, [xc, x, t], max(2000, s.calls // 100)))
    ops = controller_operations(b)
    floor = ops * float(np.median(calib_step)) / calib_ops
    median = float(np.median(ctrl))
    lines += ["", "| cart-pendulum | generated C | same Function from Python | operations → floor "
              "| generated / floor | Python / generated |", "|---|---|---|---|---|---|",
              f"| controller_step | {fmt(ctrl, 'ns')} | {fmt(python, 'µs')} | {ops} → "
              f"{floor:.3g} ns | {median / floor:.2g}× | {np.median(python) * 1e3 / median:.0f}× |",
              "", f"Its floor takes the calibration kernel timed in turn with it: "
              f"{fmt(calib_step, 'ns')} per call, {np.median(calib_step) / calib_ops:.3g} ns per "
              "operation."]
    result["controller"] = dict(ns=ctrl, floor=[ops * c / calib_ops for c in calib_step],
                                python_ns=[1e3 * us for us in python])
    return lines, result


def controller_operations(b) -> int:
    """Operations of one controller period: the SX form of ``controller_step`` (its MX core and
    table lookup expanded)."""
    return operation_count(b.controller.step)


def lqr_table(s: Settings) -> tuple[list[str], dict]:
    from scipy.integrate import solve_ivp

    rows = ["| states 2(n-1) | ours: P(t0) (CARE + one Van Loan exponential) | error vs CARE | "
            "scipy solve_ivp (RK45, rtol 1e-8) on the Riccati ODE | error vs CARE | scipy / ours |",
            "|---|---|---|---|---|---|"]
    result = {}
    horizon = 20.0
    for n_a in range(1, 6):
        A, B = reference_model(n_a)
        Qb = Q_bar(100.0 * np.eye(n_a))
        R = np.eye(n_a)
        Qf = np.zeros((2 * n_a, 2 * n_a))
        P_care = care(A, B, Qb, R)
        ours = timed(lambda: riccati_at(A, B, Qb, R, Qf, horizon), s.repeats * 3)
        P0 = riccati_at(A, B, Qb, R, Qf, horizon)
        S = B @ B.T
        size = 2 * n_a

        def rhs(_t, p):
            P = p.reshape(size, size)
            return -(A.T @ P + P @ A - P @ S @ P + Qb).ravel()

        def scipy_solve():
            return solve_ivp(rhs, (horizon, 0.0), Qf.ravel(), rtol=1e-8, atol=1e-10)

        theirs = timed(scipy_solve, s.repeats)
        P_ivp = scipy_solve().y[:, -1].reshape(size, size)
        scale = np.max(np.abs(P_care))
        e_ours = float(np.max(np.abs(P0 - P_care)) / scale)
        e_ivp = float(np.max(np.abs(P_ivp - P_care)) / scale)
        rows.append(f"| {size} | {fmt(ours, 'ms', 1e3)} | {e_ours:.1e} | {fmt(theirs, 'ms', 1e3)} "
                    f"| {e_ivp:.1e} | {np.median(theirs) / np.median(ours):.0f}× |")
        result[size] = (float(np.median(ours)), e_ours, float(np.median(theirs)), e_ivp)
    return rows, result


CLOSED_LOOP = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "cart_pendulum.h"
/* the compiled closed loop: controller_step, plant_step and Gaussian dW (xorshift64* and
   Box-Muller), restarted from xc0 every RESTART periods so that t stays in the design's range */
#define RESTART 20000
static double now(void) { struct timespec s; clock_gettime(CLOCK_MONOTONIC, &s);
  return s.tv_sec + 1e-9 * s.tv_nsec; }
static unsigned long long state = 88172645463325252ULL;
static double uniform(void) { state ^= state >> 12; state ^= state << 25; state ^= state >> 27;
  return ((state * 2685821657736338717ULL) >> 11) * (1.0 / 9007199254740992.0); }
int main(int argc, char** argv) {
  long steps = atol(argv[1]), k;
  static casadi_real xc_a[NXC], xc_b[NXC], w[WORK];
  casadi_real *xc = xc_a, *xc_next = xc_b, *swap;
  casadi_real x_a[4], x_b[4], *x = x_a, *x_next = x_b, tau[1], dW[2], t, sum = 0;
  const casadi_real* arg[16]; casadi_real* res[16]; casadi_int iw[16];
  double t0 = now();
  for (k = 0; k < steps; ++k) {
    double u1, u2, radius;
    if (k % RESTART == 0) {
      res[0] = xc; cart_pendulum_controller_init(arg, res, iw, w, 0);
      x[0] = x[1] = x[3] = 0; x[2] = CART_START_VELOCITY;  /* on the plan, as xc0 */
    }
    t = (k % RESTART) * DT;
    arg[0] = xc; arg[1] = x; arg[2] = &t; res[0] = xc_next; res[1] = tau;
    cart_pendulum_controller_step(arg, res, iw, w, 0);
    u1 = uniform(); u2 = uniform();  /* one Box-Muller pair: both normals */
    radius = sqrt(DT) * sqrt(-2.0 * log(u1 + 1e-300));
    dW[0] = radius * cos(6.283185307179586 * u2);
    dW[1] = radius * sin(6.283185307179586 * u2);
    arg[0] = x; arg[1] = tau; arg[2] = dW; res[0] = x_next;
    cart_pendulum_plant_step(arg, res, iw, w, 0);
    swap = xc; xc = xc_next; xc_next = swap;  /* no copies: the buffers alternate */
    swap = x; x = x_next; x_next = swap;
    sum += x[1];
  }
  printf("%.6f %.17g\n", now() - t0, sum);
  return 0;
}
"""


def closed_loop_program(b, folder: Path, generated: Path | None = None) -> Path:
    """The compiled closed loop of the cart-pendulum's generated C (controller_step, plant_step
    and Box–Muller dW on one core): ``exe STEPS`` prints seconds and a checksum. ``generated``:
    the ``cart_pendulum.c`` to use (default the shipped folder's)."""
    folder.mkdir(parents=True, exist_ok=True)
    work_size = max(f.sz_w() for f in (b.controller.init, b.controller.step, b.plant_step))
    source = CLOSED_LOOP.replace("NXC", str(b.controller.nxc)).replace("WORK", str(work_size)) \
        .replace("DT", repr(b.design.controller.dt)) \
        .replace("CART_START_VELOCITY", repr(float(b.plan.dq0[0])))
    (folder / "loop.c").write_text(source)
    generated = generated or HERE.parent / "generated" / "cart_pendulum" / "cart_pendulum.c"
    return compile_program(folder, "loop", [folder / "loop.c", generated],
                           [f"-I{generated.parent}"])


def closed_loop(s: Settings, work: Path) -> tuple[list[str], dict]:
    from pjnn_sym.simulate import simulate

    b = build(load_design(HERE.parent / "designs" / "cart_pendulum.py"))
    exe = closed_loop_program(b, work / "closed_loop")
    compiled, python, numpy_rate = [], [], []
    steps = 2000
    for k in range(s.repeats):  # interleaved; the two slow loops on every other round
        out = subprocess.run([str(exe), str(s.loop_steps)], capture_output=True, text=True,
                             check=True)
        compiled.append(s.loop_steps / float(out.stdout.split()[0]))
        if k % 2 == 1 or s.repeats == 1:
            start = time.perf_counter()
            simulate(b.controller.step, b.controller.xc0, b.plant_step,
                     np.concatenate([b.plan.q0, b.plan.dq0]),  # on the plan, as xc0
                     list(range(s.python_seeds)), b.design.controller.dt, 0.0,
                     steps * b.design.controller.dt, progress=False, engine="casadi")
            python.append(s.python_seeds * steps / (time.perf_counter() - start))
            numpy_rate.append(s.numpy_steps / cart_numpy_loop(b, s.numpy_steps,
                                                              len(numpy_rate)))
    ratio = float(np.median(compiled) / np.median(numpy_rate))
    lines = ["| loop (cart-pendulum, one core) | steps per second | against numpy |",
             "|---|---|---|",
             f"| compiled C: controller_step + plant_step + Box–Muller dW | "
             f"{fmt(compiled, 'steps/s', digits=3)} | {ratio:.0f}× |",
             f"| Python: the same CasADi Functions, mapaccum × map over {s.python_seeds} seeds | "
             f"{fmt(python, 'steps/s')} | {np.median(python) / np.median(numpy_rate):.1f}× |",
             f"| numpy: the controller period and an Euler–Maruyama step written with numpy | "
             f"{fmt(numpy_rate, 'steps/s')} | 1× |"]
    return lines, dict(compiled=compiled, numpy=numpy_rate)


def compile_seconds(path: Path) -> float:
    """CPU time (user + system, the compiler's processes) of one ``gcc -std=c99 -O2 -c``: the
    compiler's work, not the wall clock, which on a shared machine also counts other tenants."""
    process = subprocess.Popen(["gcc", "-std=c99", "-O2", "-c", str(path), "-o",
                                str(path.with_suffix(".o"))])
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    if process.returncode != 0:
        raise RuntimeError(f"gcc failed on {path}")
    return usage.ru_utime + usage.ru_stime


def code_size(s: Settings, work: Path) -> tuple[list[str], dict]:
    """C size and compile time of every generated function against the forward dynamics alone.

    The two files are compiled in turn, ``repeats + 4`` times each. The compiler's work is
    deterministic, so the least disturbed run, the minimum, is its estimate; the ratio of
    minima decides the target, the ratio of medians is shown beside it. Identical sources
    (the chain's forward dynamics alone, in two rows) are compiled once."""
    rows = ["| design | model functions | C size | compile, every function (gcc -O2, CPU) | "
            "forward_dynamics alone | ratio of minima | ratio of medians |",
            "|---|---|---|---|---|---|---|"]
    result = {}
    designs = [(f"chain{n}", make_design(f"chain{n}", planar_chain(n))) for n in s.chains]
    # the 8-link chain once more with the closed forms, to show what the recursion saves
    designs += [("chain8 (closed_form)", make_design("chain8", planar_chain(8),
                                                     codegen={"model": "closed_form"}))]
    designs += [(name, load_design(HERE.parent / "designs" / f"{name}.py"))
                for name in ("cart_pendulum", "rail_arm")]
    measured: dict[bytes, list[float]] = {}
    for label, design in designs:
        b = build(design)
        folder = generate(b)
        out = work / f"size_{label.split()[0]}_{design.codegen.model}"
        out.mkdir(parents=True, exist_ok=True)
        name = design.name
        (out / f"{name}.c").write_bytes(folder.files[f"{name}.c"])
        d = b.dynamics
        tau = ca.SX.sym("tau", d.n)
        ddq, _ = forward_dynamics(d, d.q, d.dq, tau)
        alone, _ = emit_c(f"{name}_fd", (ca.Function(f"{name}_forward_dynamics",
                                                     [d.q, d.dq, tau], [ddq]),), "")
        (out / f"{name}_fd.c").write_text(alone)
        full = []
        fd = measured.setdefault(alone.encode(), [])
        again = not fd
        for _ in range(s.repeats + 4):  # interleaved, so that a slow spell hits both alike
            full.append(compile_seconds(out / f"{name}.c"))
            if again:
                fd.append(compile_seconds(out / f"{name}_fd.c"))
        size = len(folder.files[f"{name}.c"])
        method = json.loads(folder.files["manifest.json"])["codegen"]["model_functions"]
        ratio = float(np.min(full) / np.min(fd))
        rows.append(f"| {label} | {method} | {size / 1024:.0f} KiB | {fmt(full, 's')} | "
                    f"{fmt(fd, 's')} | {ratio:.1f}× | {np.median(full) / np.median(fd):.1f}× |")
        result[label] = ratio
    return rows, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a run under 3 minutes")
    parser.add_argument("--out", default=str(HERE / "RESULTS.md"))
    parser.add_argument("--work", default=str(HERE.parent / "build" / "benchmarks"))
    args = parser.parse_args(argv)
    s = QUICK if args.quick else FULL
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    sections = []
    derivation_rows, derived = derivation(s, work)
    sections.append(("Derivation: planar n-link chains", derivation_rows))
    evaluation_rows, evaluated = evaluation(s, work)
    sections.append(("Evaluation, ns per call (10^6 calls with inputs varied every call)"
                     if not args.quick else "Evaluation, ns per call", evaluation_rows))
    lqr_rows, lqr = lqr_table(s)
    sections.append(("Finite-horizon LQR of the reference model over 20 s", lqr_rows))
    loop_rows, loop = closed_loop(s, work)
    sections.append(("Closed loop", loop_rows))
    size_rows, sizes = code_size(s, work)
    sections.append(("Generated code size and compile time", size_rows))
    targets = []
    if 6 in derived:
        by_minimum, by_median, timed_out = derived[6]
        bound = "> " if timed_out else ""
        targets.append((f"derivation M, C, g + partition at n = 6 ≥ 1000× sympy: "
                        f"{bound}{by_minimum:.0f}× by the ratio of minima (by medians "
                        f"{bound}{by_median:.0f}×)", by_minimum >= 1000))
    if 8 in evaluated:
        e = evaluated[8]
        targets.append((f"generated forward dynamics at n = 8 within 1.5× of the code-generated "
                        f"articulated-body algorithm: {compared(e['ours'], e['aba'])} "
                        f"({np.min(e['ours']):.0f} ns)",
                        np.min(e["ours"]) <= 1.5 * np.min(e["aba"])))
        if e["pin"] is not None:
            targets.append((f"… and ≥ 8× faster than Pinocchio's C++ aba: "
                            f"{compared(e['pin'], e['ours'])}",
                            np.min(e["pin"]) >= 8 * np.min(e["ours"])))
    if 10 in lqr:
        t_ours, e_ours, t_ivp, _ = lqr[10]
        targets.append((f"finite-horizon LQR, 10 states, 20 s: {t_ours * 1e3:.2f} ms (< 2 ms), "
                        f"P(t0) within {e_ours:.1e} of CARE (≤ 1e-10)",
                        t_ours < 2e-3 and e_ours <= 1e-10))
    ctrl = evaluated["controller"]
    targets.append((f"cart-pendulum controller_step within 3× of its floor: "
                    f"{compared(ctrl['ns'], ctrl['floor'])}",
                    np.min(ctrl["ns"]) <= 3 * np.min(ctrl["floor"])))
    targets.append((f"… and ≥ 100× faster than the CasADi Function from Python: "
                    f"{compared(ctrl['python_ns'], ctrl['ns'])}",
                    np.min(ctrl["python_ns"]) >= 100 * np.min(ctrl["ns"])))
    # rates: the least disturbed run is the fastest
    rate = compared([1 / r for r in loop["numpy"]], [1 / r for r in loop["compiled"]])
    targets.append((f"compiled closed loop ≥ 1000× the steps/s of the numpy loop: {rate}",
                    np.max(loop["compiled"]) >= 1000 * np.max(loop["numpy"])))
    if "chain8" in sizes:
        targets.append((f"complete n = 8 design compiles in ≤ 3× its forward dynamics alone: "
                        f"{sizes['chain8']:.1f}× (ratio of minima of {s.repeats + 4} compiles each)",
                        sizes["chain8"] <= 3.0))
    elapsed = time.perf_counter() - start
    lines = ["# pjnn_sym benchmarks", "",
             f"Written by `python benchmarks/run.py{' --quick' if args.quick else ''}` "
             f"({elapsed:.0f} s, {time.strftime('%Y-%m-%d')}). Medians of {s.repeats} runs with "
             f"their range (min–max), what is compared timed in turn; sympy {s.sympy_runs}× "
             "where a run takes under 10 s (else once), the symbolic stages "
             f"{s.repeats}× before and after each sympy run. Ratios of medians from this one "
             "run in the tables; the targets take the ratio of minima, with the ratio of medians "
             "beside it (the work is deterministic, so the least disturbed run estimates it; "
             f"{s.repeats + 4} compiles of each file). The symbolic stages, sympy and the "
             "compiler in CPU time, the generated code in wall time.", "", "## Machine", ""]
    lines += machine()
    lines += ["", "## Targets", ""]
    lines += [f"- {verdict(ok)}: {text}" for text, ok in targets]
    for title, rows in sections:
        lines += ["", f"## {title}", ""] + rows
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
