"""A bare-metal closed-loop demo of a generated folder for a Cortex-M4F (docs/guide.md,
"Deploying", "On a microcontroller").

``mcu_files(folder)`` returns, as relative path -> bytes (pure and deterministic), the files of a
firmware that runs the design's controller against its plant model on QEMU's ``mps2-an386``
board (ARM MPS2 with the AN386 FPGA image: a Cortex-M4 with the single-precision FPU
FPv4-SP-D16), in ``float``, and reports through semihosting. Each file is the template of the
same name in ``pjnn_sym/templates/mcu/`` (:func:`pjnn_sym.render.render`); only
``demo_config.h`` and the ``Makefile`` depend on the design:

- ``startup.S``: the vector table, a reset handler that enables the FPU (CPACR) before any
  floating-point instruction runs, copies ``.data`` from flash, zeroes ``.bss``, paints the
  stack (to measure its high-water mark), calls ``main`` and exits QEMU with ``main``'s status
  (semihosting ``SYS_EXIT_EXTENDED``); every exception exits with status 3. It also holds the
  two semihosting calls the demo uses (``SYS_WRITE0``, ``SYS_EXIT_EXTENDED``).
- ``mps2_an386.ld``: the board's memory map (4 MiB ZBT SSRAM1 at 0x00000000 holds the code and
  constants, 4 MiB ZBT SSRAM2/3 at 0x20000000 the data and the stack).
- ``demo_config.h``: the design's dimensions, period, initial state, the passive-joint target,
  the work sizes of the three functions (the static work arrays are sized from them: no heap).
- ``main.c``: ``controller_init``, then each period ``controller_step`` and ``plant_step`` with
  ``dW ~ N(0, dt I)`` from a xorshift32 generator and the polar Box-Muller method, computed with
  ``+ - * /`` and ``sqrtf`` only (correctly rounded in IEEE arithmetic), so the noise is the same
  bits on the MCU and on a PC. It prints checkpoints of the state every second, the final state,
  the RMS of the passive joint's tracking error over the second half of the run, ``max |tau|``
  and ``OK``/``FALLEN``/``NONFINITE``, each value in decimal and as its exact float bits
  (printed with integer arithmetic: ``printf("%f")`` would promote to double). The same file
  builds on the host (``make host``) as a float build printing to stdout, so the emulated run
  can be compared with a PC's.
- ``footprint.c``: two minimal programs (no controller / controller only) whose size difference
  is the flash and static RAM the controller needs.
- ``Makefile``: ``arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard
  -mfpu=fpv4-sp-d16 -O2 -Dcasadi_real=float -Wdouble-promotion``; targets ``all``, ``run``
  (QEMU), ``host``, ``run-host``, ``size``, ``clean``. The generated ``<name>.c``/``<name>.h``
  are taken from ``$(GENERATED)`` (default ``..``: the files go to ``generated/<name>/mcu/``);
  they must have been passed through :func:`pjnn_sym.single.single_precision`, or the float
  build calls double-precision functions.

Exit status of the demo: 0 tracking (the passive joint stayed inside the fall bound), 1 fallen,
2 a non-finite value, 3 a processor fault, 4 the work arrays are smaller than the functions
ask for, 5 a CasADi function returned an error.
"""

from __future__ import annotations

import ast
import json
import math
from typing import TYPE_CHECKING

import numpy as np

from .render import render

if TYPE_CHECKING:  # codegen may import this module to add the files to the folder
    from .codegen import GeneratedFolder

FALL_BOUND_RAD = 0.5  # |q_passive| >= this: the pole has fallen
DEFAULT_PERIODS = 6000  # 6 s at dt = 1 ms
DEFAULT_SEED = 20240501  # xorshift32 state; any nonzero 32-bit value
QEMU_MACHINE = "mps2-an386"
QEMU_COMMAND = ("qemu-system-arm", "-machine", QEMU_MACHINE, "-nographic",
                "-semihosting-config", "enable=on,target=native", "-kernel")

_C_FUNCTIONS = {"sin": "sinf", "cos": "cosf", "tan": "tanf", "exp": "expf", "log": "logf",
                "sqrt": "sqrtf", "tanh": "tanhf", "atan": "atanf", "fabs": "fabsf"}


def float_literal(value: float) -> str:
    """``value`` rounded to float, as a C float constant that reads back to the same float."""
    single = float(np.float32(value))
    if single == 0.0:
        return "0.0f"
    text = f"{single:.9e}"  # 9 significant digits identify every float
    return f"{text}f"


def c_target_expression(text: str) -> str:
    """The passive-joint target ``q_bd(t)`` of the design (the grammar of
    :func:`pjnn_sym.plan.parse_expression`) as a float C expression in ``t``."""
    def emit(node: ast.AST) -> str:
        if isinstance(node, ast.Expression):
            return emit(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float_literal(float(node.value))
        if isinstance(node, ast.Name) and node.id in ("t", "pi"):
            return "t" if node.id == "t" else float_literal(math.pi)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            return ("-" if isinstance(node.op, ast.USub) else "+") + f"({emit(node.operand)})"
        if isinstance(node, ast.BinOp):
            left, right = emit(node.left), emit(node.right)
            if isinstance(node.op, ast.Pow):
                return f"powf({left}, {right})"
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
            if type(node.op) in ops:
                return f"({left} {ops[type(node.op)]} {right})"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _C_FUNCTIONS and len(node.args) == 1 and not node.keywords:
            return f"{_C_FUNCTIONS[node.func.id]}({emit(node.args[0])})"
        raise ValueError(f"q_bd {text!r}: cannot translate {ast.unparse(node)!r} to C")

    return emit(ast.parse(text, mode="eval"))


def _function(folder: GeneratedFolder, suffix: str):
    wanted = f"{folder.name}_{suffix}"
    for fn in folder.functions:
        if fn.name() == wanted:
            return fn
    raise ValueError(f"{folder.name}: the generated folder has no {wanted} (a design without "
                     "a controller has no closed-loop demo)")


def demo_config(folder: GeneratedFolder, periods: int = DEFAULT_PERIODS,
                seed: int = DEFAULT_SEED) -> str:
    """``demo_config.h``: everything ``main.c`` needs to know about the design."""
    manifest = json.loads(folder.files["manifest.json"])
    functions = [_function(folder, s) for s in ("controller_init", "controller_step",
                                                "plant_step")]
    init, step, plant = functions
    n = manifest["dimensions"]["n"]
    dt = manifest["controller"]["dt"]
    if not (0 < seed < 2 ** 32) or periods < 2:
        raise ValueError("seed must be a nonzero 32-bit value and periods at least 2")
    x0 = list(manifest["plan"]["q0"]) + list(manifest["plan"]["dq0"])
    sizes = {f"SZ_{key.upper()}": max(1, max(getattr(fn, f"sz_{key}")() for fn in functions))
             for key in ("arg", "res", "iw", "w")}
    q_bd = manifest["plan"]["q_bd"]
    return render("mcu/demo_config.h", NAME=folder.name, N=n, NX=2 * n,
                  NXC=manifest["controller"]["nxc"],
                  NU=step.size_out(1)[0] * step.size_out(1)[1],
                  NW=plant.size_in(2)[0] * plant.size_in(2)[1], PASSIVE=n - 1,
                  DT=float_literal(dt), SQRT_DT=float_literal(math.sqrt(dt)), PERIODS=periods,
                  SEED=seed, FALL_BOUND=float_literal(FALL_BOUND_RAD),
                  X_START=", ".join(float_literal(v) for v in x0), Q_BD=q_bd,
                  TARGET=c_target_expression(q_bd), **sizes)


def makefile(name: str) -> str:
    """The MCU and host builds of the demo (honours ``CC``, ``HOSTCC``, ``CFLAGS``, ``QEMU``)."""
    return render("mcu/Makefile", NAME=name, QEMU_ARGS=" ".join(QEMU_COMMAND[1:]))


def mcu_files(folder: GeneratedFolder, periods: int = DEFAULT_PERIODS,
              seed: int = DEFAULT_SEED) -> dict[str, bytes]:
    """The files of the Cortex-M4F demo of ``folder`` (relative path -> bytes, deterministic).

    Parameters
    ----------
    folder : GeneratedFolder
        The design's generated folder (:func:`pjnn_sym.codegen.generate`); its design must have
        a controller and a passive-joint target.
    periods : int
        Control periods simulated (default 6000: 6 s at dt = 1 ms).
    seed : int
        Nonzero 32-bit state of the xorshift32 noise generator.
    """
    files = {
        "startup.S": render("mcu/startup.S"),
        "mps2_an386.ld": render("mcu/mps2_an386.ld"),
        "demo_config.h": demo_config(folder, periods, seed),
        "main.c": render("mcu/main.c"),
        "footprint.c": render("mcu/footprint.c"),
        "Makefile": makefile(folder.name),
    }
    return {path: text.encode() for path, text in files.items()}
