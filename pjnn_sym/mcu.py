"""A bare-metal closed-loop demo of a generated folder for a Cortex-M4F (issue 5, point 6).

``mcu_files(folder)`` returns, as relative path -> bytes (pure and deterministic), the files of a
firmware that runs the design's controller against its plant model on QEMU's ``mps2-an386``
board (ARM MPS2 with the AN386 FPGA image: a Cortex-M4 with the single-precision FPU
FPv4-SP-D16), in ``float``, and reports through semihosting:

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
    name = folder.name
    manifest = json.loads(folder.files["manifest.json"])
    functions = [_function(folder, s) for s in ("controller_init", "controller_step",
                                                "plant_step")]
    init, step, plant = functions
    n = manifest["dimensions"]["n"]
    nxc = manifest["controller"]["nxc"]
    dt = manifest["controller"]["dt"]
    nu = step.size_out(1)[0] * step.size_out(1)[1]
    nw = plant.size_in(2)[0] * plant.size_in(2)[1]
    if not (0 < seed < 2 ** 32) or periods < 2:
        raise ValueError("seed must be a nonzero 32-bit value and periods at least 2")
    x0 = list(manifest["plan"]["q0"]) + list(manifest["plan"]["dq0"])
    sizes = {key: max(1, max(getattr(fn, f"sz_{key}")() for fn in functions))
             for key in ("arg", "res", "iw", "w")}
    works = "\n".join(f"#define DEMO_{s.upper()}_WORK {name}_{s}_work"
                      for s in ("controller_init", "controller_step", "plant_step"))
    return f"""/* Generated by pjnn_sym for design '{name}': configuration of the closed-loop demo. */
#ifndef DEMO_CONFIG_H
#define DEMO_CONFIG_H

#include "{name}.h"

#define DEMO_NAME "{name}"
#define DEMO_INIT {name}_controller_init
#define DEMO_STEP {name}_controller_step
#define DEMO_PLANT {name}_plant_step
{works}

#define DEMO_N {n}            /* joints; x = [q; dq], the passive joint last */
#define DEMO_NX {2 * n}
#define DEMO_NXC {nxc}        /* controller state */
#define DEMO_NU {nu}          /* actuated torques */
#define DEMO_NW {nw}          /* Wiener increments */
#define DEMO_PASSIVE {n - 1}  /* index of the passive joint's angle in x */
#define DEMO_DT {float_literal(dt)}
#define DEMO_SQRT_DT {float_literal(math.sqrt(dt))}
#define DEMO_PERIODS {periods}L
#define DEMO_SEED {seed}u
#define DEMO_FALL_BOUND {float_literal(FALL_BOUND_RAD)}
#define DEMO_X0 {{{", ".join(float_literal(v) for v in x0)}}}
/* the passive joint's target q_bd(t) = {manifest["plan"]["q_bd"]} */
#define DEMO_TARGET(t) ({c_target_expression(manifest["plan"]["q_bd"])})

/* work sizes: the largest of controller_init, controller_step and plant_step (at least 1) */
#define DEMO_SZ_ARG {sizes["arg"]}
#define DEMO_SZ_RES {sizes["res"]}
#define DEMO_SZ_IW {sizes["iw"]}
#define DEMO_SZ_W {sizes["w"]}

#endif
"""


STARTUP = r"""/* Generated by pjnn_sym: Cortex-M4F start-up for QEMU's mps2-an386 (semihosting). */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

    .equ CPACR, 0xE000ED88            /* Coprocessor Access Control Register */
    .equ SYS_WRITE0, 0x04
    .equ SYS_EXIT_EXTENDED, 0x20
    .equ ADP_STOPPED_APPLICATION_EXIT, 0x20026
    .equ STACK_PAINT, 0x5AA5C33C
    .equ STATUS_FAULT, 3

    .section .isr_vector, "a", %progbits
    .align 2
    .global __isr_vector
__isr_vector:
    .word __stack_top                 /* initial SP */
    .word Reset_Handler
    .word Fault_Handler               /* NMI */
    .word Fault_Handler               /* HardFault */
    .word Fault_Handler               /* MemManage */
    .word Fault_Handler               /* BusFault */
    .word Fault_Handler               /* UsageFault */
    .word 0, 0, 0, 0
    .word Fault_Handler               /* SVCall */
    .word Fault_Handler               /* DebugMonitor */
    .word 0
    .word Fault_Handler               /* PendSV */
    .word Fault_Handler               /* SysTick */

    .text
    .thumb_func
    .global Reset_Handler
    .type Reset_Handler, %function
Reset_Handler:
    /* 1. the FPU: full access to CP10 and CP11 (CPACR bits 20-23), before any float code */
    ldr r0, =CPACR
    ldr r1, [r0]
    orr r1, r1, #(0xF << 20)
    str r1, [r0]
    dsb
    isb
    /* 2. .data: its initial values, from flash */
    ldr r0, =__data_load__
    ldr r1, =__data_start__
    ldr r2, =__data_end__
1:  cmp r1, r2
    bhs 2f
    ldr r3, [r0], #4
    str r3, [r1], #4
    b 1b
    /* 3. .bss: zero */
2:  ldr r1, =__bss_start__
    ldr r2, =__bss_end__
    movs r3, #0
3:  cmp r1, r2
    bhs 4f
    str r3, [r1], #4
    b 3b
    /* 4. paint the stack: demo_stack_used() finds the deepest word overwritten */
4:  ldr r1, =__stack_limit
    mov r2, sp
    ldr r3, =STACK_PAINT
5:  cmp r1, r2
    bhs 6f
    str r3, [r1], #4
    b 5b
6:  bl main
    b semihost_exit                   /* main's status, r0 */
    .size Reset_Handler, . - Reset_Handler

    .thumb_func
    .type Fault_Handler, %function
Fault_Handler:
    movs r0, #STATUS_FAULT
    b semihost_exit
    .size Fault_Handler, . - Fault_Handler

/* void semihost_write0(const char *s): SYS_WRITE0, a NUL-terminated string to the console */
    .thumb_func
    .global semihost_write0
    .type semihost_write0, %function
semihost_write0:
    mov r1, r0
    movs r0, #SYS_WRITE0
    bkpt 0xAB
    bx lr
    .size semihost_write0, . - semihost_write0

/* void semihost_exit(int status): SYS_EXIT_EXTENDED {ApplicationExit, status}; QEMU exits
   with the status */
    .thumb_func
    .global semihost_exit
    .type semihost_exit, %function
semihost_exit:
    sub sp, sp, #8
    ldr r1, =ADP_STOPPED_APPLICATION_EXIT
    str r1, [sp]
    str r0, [sp, #4]
    mov r1, sp
    movs r0, #SYS_EXIT_EXTENDED
    bkpt 0xAB
7:  b 7b
    .size semihost_exit, . - semihost_exit

/* unsigned long demo_stack_used(void): bytes of stack written since reset */
    .thumb_func
    .global demo_stack_used
    .type demo_stack_used, %function
demo_stack_used:
    ldr r0, =__stack_limit
    ldr r1, =__stack_top
    ldr r2, =STACK_PAINT
8:  cmp r0, r1
    bhs 9f
    ldr r3, [r0]
    cmp r3, r2
    bne 9f
    adds r0, r0, #4
    b 8b
9:  subs r0, r1, r0
    bx lr
    .size demo_stack_used, . - demo_stack_used
"""


LINKER_SCRIPT = """/* Generated by pjnn_sym: memory map of QEMU's mps2-an386 (MPS2 + AN386, Cortex-M4F).
   ZBT SSRAM1 (4 MiB at 0x00000000) plays the flash: vector table, code, constants and the
   initial values of .data; ZBT SSRAM2/3 (4 MiB at 0x20000000) holds .data, .bss and the stack. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(Reset_Handler)
STACK_SIZE = 0x10000;

SECTIONS
{
  .text :
  {
    KEEP(*(.isr_vector))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx :
  {
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
  } > FLASH

  .data :
  {
    . = ALIGN(4);
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    __bss_start__ = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM

  .stack (NOLOAD) :
  {
    . = ALIGN(8);
    __stack_limit = .;
    . = . + STACK_SIZE;
    . = ALIGN(8);
    __stack_top = .;
  } > RAM
}
"""


MAIN = r"""/* Generated by pjnn_sym: the closed-loop demo in float, on the MCU (semihosting, define
   DEMO_SEMIHOSTING) or on a PC (stdout). Controller and plant from the generated C, dW from a
   xorshift32 generator by the polar method with a portable logarithm (+ - * / only): the same
   noise bits on every IEEE machine. All values are printed in decimal and as their float bits,
   with integer arithmetic only (no printf: it would promote float to double). */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "demo_config.h"

#ifdef DEMO_SEMIHOSTING
void semihost_write0(const char *s);
unsigned long demo_stack_used(void);
static void put(const char *s) { semihost_write0(s); }
#else
#include <stdio.h>
static void put(const char *s) { fputs(s, stdout); }
#endif

/* work arrays, sized from the functions' work sizes (demo_config.h): no heap */
static const casadi_real *arg[DEMO_SZ_ARG];
static casadi_real *res[DEMO_SZ_RES];
static casadi_int iw[DEMO_SZ_IW];
static casadi_real w[DEMO_SZ_W];

/* the demo is the float build: x0, t and the reports are float */
typedef char demo_requires_float_casadi_real[sizeof(casadi_real) == sizeof(float) ? 1 : -1];

static casadi_real xc_a[DEMO_NXC], xc_b[DEMO_NXC];
static casadi_real x_a[DEMO_NX], x_b[DEMO_NX];

/* ---- output without printf ---- */
static char line[512];
static size_t used;

static void emit(const char *s) { while (*s && used + 1 < sizeof line) line[used++] = *s++; }
static void flush(void) { line[used++] = '\n'; line[used] = '\0'; put(line); used = 0; }

static void emit_uint(unsigned long v)
{
  char digits[24];
  int k = 0;
  do { digits[k++] = (char)('0' + v % 10u); v /= 10u; } while (v);
  while (k) { char c[2] = {digits[--k], '\0'}; emit(c); }
}

static uint32_t bits_of(float v) { uint32_t b; memcpy(&b, &v, sizeof b); return b; }

static void emit_bits(float v)
{
  static const char hex[] = "0123456789abcdef";
  uint32_t b = bits_of(v);
  char s[9];
  int k;
  for (k = 7; k >= 0; --k) { s[k] = hex[b & 0xFu]; b >>= 4; }
  s[8] = '\0';
  emit(s);
}

/* v as [-]d.dddddde[+-]dd: 7 significant digits (display only: the bits are exact) */
static void emit_float(float v)
{
  long e = 0;
  unsigned long m;
  if (v != v) { emit("nan"); return; }
  emit(v < 0.0f ? "-" : "+");
  if (v < 0.0f) v = -v;
  if (v > 3.4e38f) { emit("inf"); return; }
  if (v != 0.0f) {
    while (v >= 10.0f) { v /= 10.0f; ++e; }
    while (v < 1.0f) { v *= 10.0f; --e; }
  }
  m = (unsigned long)(v * 1.0e6f + 0.5f);
  if (m >= 10000000ul) { m /= 10u; ++e; }
  {
    char s[9];
    int k;
    for (k = 7; k >= 0; --k) {
      if (k == 1) { s[k] = '.'; continue; }
      s[k] = (char)('0' + m % 10u);
      m /= 10u;
    }
    s[8] = '\0';
    emit(s);
  }
  emit(e < 0 ? "e-" : "e+");
  if (e < 0) e = -e;
  if (e < 10) emit("0");
  emit_uint((unsigned long)e);
}

/* "key v1 v2 ... | bits b1 b2 ..." */
static void emit_values(const char *key, const float *v, int n)
{
  int k;
  emit(key);
  for (k = 0; k < n; ++k) { emit(" "); emit_float(v[k]); }
  emit(" | bits");
  for (k = 0; k < n; ++k) { emit(" "); emit_bits(v[k]); }
  flush();
}

/* ---- noise: xorshift32, uniform in (0, 1), polar Box-Muller ---- */
static uint32_t rng_state = DEMO_SEED;

static float uniform(void)
{
  uint32_t s = rng_state;
  s ^= s << 13; s ^= s >> 17; s ^= s << 5;
  rng_state = s;
  return ((float)(s >> 8) + 0.5f) * (1.0f / 16777216.0f);  /* (k + 1/2) 2^-24, never 0 or 1 */
}

/* natural logarithm of s > 0 (normal), with + - * / only: s = 2^e m, m in [sqrt(1/2), sqrt(2)),
   log m = 2 atanh(z), z = (m - 1)/(m + 1), |z| < 0.172, by its series to z^11 */
static float portable_logf(float s)
{
  uint32_t b = bits_of(s);
  long e = (long)((b >> 23) & 0xFFu) - 127;
  float m, z, z2, series;
  b = (b & 0x007FFFFFu) | 0x3F800000u;
  memcpy(&m, &b, sizeof m);
  if (m > 1.41421356f) { m *= 0.5f; ++e; }
  z = (m - 1.0f) / (m + 1.0f);
  z2 = z * z;
  series = 1.0f + z2 * (1.0f / 3.0f + z2 * (1.0f / 5.0f + z2 * (1.0f / 7.0f
           + z2 * (1.0f / 9.0f + z2 * (1.0f / 11.0f)))));
  return (float)e * 0.693147181f + 2.0f * z * series;
}

static float spare;
static int has_spare;

static float normal(void)
{
  float u, v, s, f;
  if (has_spare) { has_spare = 0; return spare; }
  do {
    u = 2.0f * uniform() - 1.0f;
    v = 2.0f * uniform() - 1.0f;
    s = u * u + v * v;
  } while (s >= 1.0f);
  f = sqrtf(-2.0f * portable_logf(s) / s);
  spare = v * f;
  has_spare = 1;
  return u * f;
}

static int is_finite(float v) { return v == v && v - v == 0.0f; }

static int all_finite(const casadi_real *v, int n)
{
  int k;
  for (k = 0; k < n; ++k) if (!is_finite(v[k])) return 0;
  return 1;
}

static int work_fits(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *))
{
  casadi_int a, r, i, ww;
  work(&a, &r, &i, &ww);
  return a <= DEMO_SZ_ARG && r <= DEMO_SZ_RES && i <= DEMO_SZ_IW && ww <= DEMO_SZ_W;
}

int main(void)
{
  static const float x0[DEMO_NX] = DEMO_X0;
  casadi_real *xc = xc_a, *xc_next = xc_b, *x = x_a, *x_next = x_b;
  casadi_real tau[DEMO_NU], dW[DEMO_NW];
  float sum_e2 = 0.0f, max_tau = 0.0f, rms;
  long k, window = 0, half = DEMO_PERIODS / 2, per_second = (long)(1.0f / DEMO_DT + 0.5f);
  int status = 0, i;
#ifdef DEMO_SEMIHOSTING
  unsigned long stack_controller = 0;
#endif

  emit("demo "); emit(DEMO_NAME); emit(": float, "); emit_uint((unsigned long)DEMO_PERIODS);
  emit(" periods, dt "); emit_float(DEMO_DT); emit(" s, seed "); emit_uint(DEMO_SEED); flush();
  if (!work_fits(DEMO_CONTROLLER_INIT_WORK) || !work_fits(DEMO_CONTROLLER_STEP_WORK)
      || !work_fits(DEMO_PLANT_STEP_WORK)) {
    emit("status WORK"); flush();
    return 4;
  }
  memcpy(x, x0, sizeof x0);
  res[0] = xc;
  if (DEMO_INIT(arg, res, iw, w, 0)) { emit("status ERROR"); flush(); return 5; }

  for (k = 0; k < DEMO_PERIODS; ++k) {
    float t = (float)k * DEMO_DT, t_next = (float)(k + 1) * DEMO_DT, e;
    casadi_real *swap;
    arg[0] = xc; arg[1] = x; arg[2] = &t;
    res[0] = xc_next; res[1] = tau;
    if (DEMO_STEP(arg, res, iw, w, 0)) { status = 5; break; }
#ifdef DEMO_SEMIHOSTING
    if (k == 0) stack_controller = demo_stack_used();
#endif
    if (!all_finite(tau, DEMO_NU) || !all_finite(xc_next, DEMO_NXC)) { status = 2; break; }
    for (i = 0; i < DEMO_NU; ++i) if (fabsf(tau[i]) > max_tau) max_tau = fabsf(tau[i]);
    for (i = 0; i < DEMO_NW; ++i) dW[i] = DEMO_SQRT_DT * normal();
    arg[0] = x; arg[1] = tau; arg[2] = dW;
    res[0] = x_next;
    if (DEMO_PLANT(arg, res, iw, w, 0)) { status = 5; break; }
    swap = xc; xc = xc_next; xc_next = swap;
    swap = x; x = x_next; x_next = swap;
    if (!all_finite(x, DEMO_NX)) { status = 2; break; }
    e = x[DEMO_PASSIVE] - DEMO_TARGET(t_next);
    if (k + 1 > half) { sum_e2 += e * e; ++window; }
    if ((k + 1) % per_second == 0) {
      float row[DEMO_NX + 1 + DEMO_NU];
      row[0] = t_next;
      for (i = 0; i < DEMO_NX; ++i) row[1 + i] = x[i];
      for (i = 0; i < DEMO_NU; ++i) row[1 + DEMO_NX + i] = tau[i];
      emit_values("t_x_tau", row, DEMO_NX + 1 + DEMO_NU);
    }
    if (fabsf(x[DEMO_PASSIVE]) >= DEMO_FALL_BOUND) { status = 1; break; }
  }
  rms = window ? sqrtf(sum_e2 / (float)window) : 0.0f;
  emit_values("final_x", x, DEMO_NX);
  emit("periods "); emit_uint((unsigned long)k); flush();
  emit_values("rms_passive_error_second_half", &rms, 1);
  emit_values("max_abs_tau", &max_tau, 1);
#ifdef DEMO_SEMIHOSTING
  emit("stack_bytes_controller "); emit_uint(stack_controller); flush();
  emit("stack_bytes_total "); emit_uint(demo_stack_used()); flush();
#endif
  emit(status == 0 ? "status OK" : status == 1 ? "status FALLEN"
       : status == 2 ? "status NONFINITE" : "status ERROR");
  flush();
  return status;
}
"""


FOOTPRINT = r"""/* Generated by pjnn_sym: what the controller costs. Built twice: without
   FOOTPRINT_CONTROLLER (start-up only) and with it (controller_init and one controller_step on
   volatile inputs); the difference of the two images is the controller's flash and static RAM. */
#include "demo_config.h"

#ifdef FOOTPRINT_CONTROLLER
static const casadi_real *arg[DEMO_SZ_ARG];
static casadi_real *res[DEMO_SZ_RES];
static casadi_int iw[DEMO_SZ_IW];
static casadi_real w[DEMO_SZ_W];
static casadi_real xc[DEMO_NXC], xc_next[DEMO_NXC], x[DEMO_NX], t, tau[DEMO_NU];
volatile casadi_real sensor[DEMO_NX + 1], actuator[DEMO_NU];

int main(void)
{
  int i;
  res[0] = xc;
  if (DEMO_INIT(arg, res, iw, w, 0)) return 5;
  for (i = 0; i < DEMO_NX; ++i) x[i] = sensor[i];
  t = sensor[DEMO_NX];
  arg[0] = xc; arg[1] = x; arg[2] = &t;
  res[0] = xc_next; res[1] = tau;
  if (DEMO_STEP(arg, res, iw, w, 0)) return 5;
  for (i = 0; i < DEMO_NU; ++i) actuator[i] = tau[i];
  return 0;
}
#else
int main(void) { return 0; }
#endif
"""


def makefile(name: str) -> str:
    """The MCU and host builds of the demo (honours ``CC``, ``HOSTCC``, ``CFLAGS``, ``QEMU``)."""
    return f"""# Generated by pjnn_sym: closed-loop demo of '{name}' on a Cortex-M4F (QEMU mps2-an386).
# $(GENERATED) holds {name}.c and {name}.h, passed through pjnn_sym.single.single_precision.
NAME := {name}
GENERATED ?= ..
CC := arm-none-eabi-gcc
SIZE ?= arm-none-eabi-size
HOSTCC ?= cc
QEMU ?= qemu-system-arm
ARCH := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
WARN := -std=c99 -Wall -Wextra -Werror -pedantic -Wdouble-promotion
# -ffp-contract=off: no fused multiply-add, so MCU and PC round the same operations;
# -fno-math-errno: sqrtf becomes the VSQRT instruction and libm keeps no errno in RAM
REAL := -Dcasadi_real=float -Dcasadi_int=int -ffp-contract=off -fno-math-errno
CFLAGS ?= -O2
MCUFLAGS := $(ARCH) $(WARN) $(REAL) -ffunction-sections -fdata-sections -I. -I$(GENERATED) $(CFLAGS)
LDFLAGS_MCU := $(ARCH) -nostartfiles -T mps2_an386.ld -Wl,--gc-sections
HOSTFLAGS := $(WARN) $(REAL) -I. -I$(GENERATED) $(CFLAGS)

.PHONY: all run host run-host size clean
all: demo.elf footprint_base.elf footprint_controller.elf

$(NAME).o: $(GENERATED)/$(NAME).c $(GENERATED)/$(NAME).h
\t$(CC) $(MCUFLAGS) -c $< -o $@
startup.o: startup.S
\t$(CC) $(ARCH) -c $< -o $@
main.o: main.c demo_config.h $(GENERATED)/$(NAME).h
\t$(CC) $(MCUFLAGS) -Wfloat-conversion -DDEMO_SEMIHOSTING -c $< -o $@
footprint_base.o: footprint.c demo_config.h
\t$(CC) $(MCUFLAGS) -c $< -o $@
footprint_controller.o: footprint.c demo_config.h
\t$(CC) $(MCUFLAGS) -DFOOTPRINT_CONTROLLER -c $< -o $@

demo.elf: startup.o main.o $(NAME).o mps2_an386.ld
\t$(CC) $(LDFLAGS_MCU) startup.o main.o $(NAME).o -lm -o $@
footprint_%.elf: startup.o footprint_%.o $(NAME).o mps2_an386.ld
\t$(CC) $(LDFLAGS_MCU) startup.o footprint_$*.o $(NAME).o -lm -o $@

run: demo.elf
\t$(QEMU) {" ".join(QEMU_COMMAND[1:])} demo.elf

size: all
\t$(SIZE) demo.elf footprint_base.elf footprint_controller.elf

# the same main.c on the PC, in float, printing to stdout
host: demo_host
demo_host: main.c demo_config.h $(GENERATED)/$(NAME).c $(GENERATED)/$(NAME).h
\t$(HOSTCC) $(HOSTFLAGS) main.c $(GENERATED)/$(NAME).c -lm -o $@
run-host: demo_host
\t./demo_host

clean:
\trm -f *.o *.elf demo_host
"""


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
        "startup.S": STARTUP,
        "mps2_an386.ld": LINKER_SCRIPT,
        "demo_config.h": demo_config(folder, periods, seed),
        "main.c": MAIN,
        "footprint.c": FOOTPRINT,
        "Makefile": makefile(folder.name),
    }
    return {path: text.encode() for path, text in files.items()}
