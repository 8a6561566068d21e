"""Stage 'codegen', deployment part: the typed C API, the closed-loop demo program and the build
files of a generated folder (issue 5; DESIGN.md, "The generated folder").

For a design with a controller, ``<name>_api.h`` / ``<name>_api.c`` wrap the CasADi functions
in one struct per controller that the user allocates (static or on the stack; no heap, no
global state, so several controllers in one process do not interfere):

.. code-block:: c

    <name>_ctrl c;                       /* holds xc and the CasADi work arrays */
    <name>_ctrl_start(&c, x);            /* xc = controller_init(), started at x */
    int rc = <name>_ctrl_step(&c, x, t, tau_a);   /* one period */

``<name>_ctrl_step`` returns ``<NAME>_OK`` (0) or a documented nonzero code: a non-finite
measurement or time (``<NAME>_E_INPUT``), a finite measurement outside the plausibility bounds
of :mod:`pjnn_sym.plausible` (``<NAME>_E_RANGE``), a time outside the LQR horizon the
controller was designed for (``<NAME>_E_TIME``), a step whose result is not finite
(``<NAME>_E_OUTPUT``), or a NULL argument (``<NAME>_E_NULL``). On any nonzero code ``tau_a`` is
set to 0 (when it is not NULL) and the controller state is left untouched: a bad sensor sample
does not poison the learned weights. The step is computed into scratch space and copied into
the state only when everything is finite.

``<name>_demo.c`` simulates the plant (``plant_step``) under the controller in C, with a small
built-in PRNG (xorshift64*, Box–Muller) for ``dW``, writes CSV and exits nonzero if the passive
joint falls or a value turns non-finite; :func:`demo_increments` reproduces its ``dW`` in Python.
"""

from __future__ import annotations

import numpy as np

from .plan import rig_start
from .plausible import plausibility_bounds

FALL_ANGLE = 0.5  # rad: the demo's "fallen" threshold of the passive joint (issue 4's bound)
DEMO_SECONDS = 20.0
DEMO_SEED = 1


def _macro(name: str) -> str:
    return name.upper()


def _work(functions) -> dict:
    """The largest work sizes over ``functions`` (CasADi ``sz_arg, sz_res, sz_iw, sz_w``)."""
    return {key: max(max(getattr(fn, f"sz_{key}")() for fn in functions), 1)
            for key in ("arg", "res", "iw", "w")}


def _uncertified(N: str, name: str, certificate: dict | None) -> str:
    """The guard of an API whose closed-loop certificate did not pass (empty otherwise)."""
    if certificate is None or certificate.get("passed", False):
        return ""
    first = certificate["failures"][0] if certificate["failures"] else "see manifest.json"
    first = first.replace("*/", "* /")
    return (f"\n/* UNCERTIFIED: this controller failed its closed-loop certificate (manifest.json,\n"
            f" * 'certificate'), first: {first}\n"
            f" * It was written with --allow-uncertified. Define {N}_ACCEPT_UNCERTIFIED to build "
            "it anyway. */\n"
            f"#ifndef {N}_ACCEPT_UNCERTIFIED\n"
            f"#error \"{name}: uncertified controller (see manifest.json 'certificate'); define "
            f"{N}_ACCEPT_UNCERTIFIED to accept it\"\n#endif\n"
            f"#define {N}_UNCERTIFIED 1\n")


def api_header(b, certificate: dict | None = None) -> str:
    """``<name>_api.h``: dimensions, period, return codes, the controller and plant structs;
    for a ``certificate`` that did not pass, an ``#error`` unless the integrator defines
    ``<NAME>_ACCEPT_UNCERTIFIED``."""
    name = b.design.name
    N = _macro(name)
    c = b.controller
    n = b.dynamics.n
    est = b.estimator
    ctrl_work = _work([c.step, c.init] + ([est.step] if est is not None else []))
    plant_work = _work([b.plant_step])
    w = b.design.reference.weights
    real = "((casadi_real){!r})".format
    effort = b.design.limits.effort
    if effort is None:
        limit_doc = " The actuators are not limited: tau_a is not clipped."
        limit_macros = ""
    else:
        links = b.design.robot.links[:-1]
        limit_doc = (f" Actuator limits {N}_TAU_MAX_<i> (N or N m): tau_a[i] is clipped to\n"
                     f" * [-{N}_TAU_MAX_<i>, {N}_TAU_MAX_<i>], and while an actuator saturates the "
                     "weight laws hold\n * (anti-windup).")
        limit_macros = "".join(
            f"#define {N}_TAU_MAX_{i} {real(v)} /* {link.name}, {'N m' if link.is_revolute else 'N'} */\n"
            for i, (v, link) in enumerate(zip(effort, links)))
    position = b.design.limits.position
    if position is not None:
        limit_doc += (f"\n * Travel limits {N}_Q_MIN_<j>, {N}_Q_MAX_<j> (m or rad, joint j): the "
                      "plan stays within them;\n * the controller does not enforce them (a "
                      "safety layer should).")
        limit_macros += "".join(
            f"#define {N}_Q_MIN_{j} {real(p[0])} /* {link.name}, "
            f"{'rad' if link.is_revolute else 'm'} */\n#define {N}_Q_MAX_{j} {real(p[1])}\n"
            for j, (p, link) in enumerate(zip(position, b.design.robot.links)) if p is not None)
    bounds = plausibility_bounds(b)
    units = [("rad" if link.is_revolute else "m") for link in b.design.robot.links]
    units += [u + "/s" for u in units]
    symbols = [f"q[{j}] ({link.name})" for j, link in enumerate(b.design.robot.links)]
    symbols += [f"dq[{j}]" for j in range(n)]
    range_macros = "".join(
        f"#define {N}_X_MIN_{k} {real(lo)} /* {symbol}, {unit}: {rule} */\n"
        f"#define {N}_X_MAX_{k} {real(hi)}\n"
        for k, (lo, hi, symbol, unit, rule) in enumerate(zip(
            bounds.lower, bounds.upper, symbols, units, bounds.rules)))
    if est is None:
        est_macros, est_fields, est_decl = "", "", ""
    else:
        res = ", ".join(f"{r:.6g}" for r in est.sensing.resolution)
        est_macros = (f"#define {N}_NE {est.ne}\n"
                      f"#define {N}_VELOCITY_CUTOFF_HZ {real(est.sensing.cutoff)}\n")
        est_fields = (f"  casadi_real e[{N}_NE];      /* velocity estimator state (0 after reset) */\n"
                      f"  casadi_real e_next[{N}_NE];\n"
                      f"  casadi_real x_hat[{N}_NX];  /* the last estimate [q_hat; dq_hat] */\n")
        est_decl = f"""
/* One control period from the encoder positions only: q[{N}_NQ] (encoder counts times their
 * resolution: {res} m or rad) at time t -> tau_a[{N}_NU]. The velocities are estimated inside
 * the controller ({name}_estimator_step: backward difference through a first-order low-pass
 * at {N}_VELOCITY_CUTOFF_HZ; the first call after reset takes zero velocity). Return codes as
 * {name}_ctrl_step (E_RANGE: q, or the estimate x_hat, outside the plausibility bounds). On a
 * nonzero code the controller state and the last estimate do not move; a rejected sample
 * (E_INPUT, E_RANGE) restarts the velocity estimator, so that the next good sample is taken
 * at zero velocity as after a reset: an encoder outage of any length ends at the next good
 * sample, not in a velocity estimate built across the gap.
 * Use either ctrl_step or ctrl_step_q on one controller, not both. */
int {name}_ctrl_step_q({name}_ctrl *c, const casadi_real q[], casadi_real t, casadi_real tau_a[]);

/* The state estimate [q_hat; dq_hat] of the last successful ctrl_step_q, into x_hat[{N}_NX].
 * Returns {N}_OK, or {N}_E_NULL for a NULL argument. */
int {name}_ctrl_estimate(const {name}_ctrl *c, casadi_real x_hat[]);
"""
    return f"""/* Typed C API of the pjnn_sym design '{name}' (C99, no heap, no global state).
 *
 * x = [q; dq] (SI units, angles in rad), actuated joints first, the passive joint last.
 * One call of {name}_ctrl_step per control period {N}_DT, at times t = {N}_T0 + k {N}_DT in
 * [{N}_T0, {N}_T_END]: the range where the tabulated LQR gains equal their steady state (to
 * 1e-3); towards the LQR's end {N}_TF they fade and the controller is not designed to run.
 * Return codes: {N}_OK = 0; {N}_E_INPUT: x or t not finite; {N}_E_RANGE: a component of x
 * outside its plausibility bound [{N}_X_MIN_<k>, {N}_X_MAX_<k>] (a sample the rig cannot
 * produce: a glitch, a wrong unit, a wrapped counter); {N}_E_TIME: t outside
 * [{N}_T0, {N}_T_END]; {N}_E_OUTPUT: the step would produce a non-finite value; {N}_E_NULL: a
 * NULL argument. On any nonzero code tau_a is set to 0 (if it is not NULL) and the controller
 * state is left untouched (past {N}_T_END every call with a plausible sample returns {N}_E_TIME
 * and zero effort).
 * Zero effort on a rejected sample is this API's choice; an integrator who prefers to hold the
 * last torque keeps the last tau_a returned with {N}_OK and applies it instead (bounded in time
 * by the application's safety layer). Several {name}_ctrl in one process are independent.
 *{limit_doc}
 * Every translation unit must see the same casadi_real and casadi_int (the struct layout
 * depends on them); {name}_api.c must not be compiled with -ffinite-math-only (-ffast-math).
 */
#ifndef {N}_API_H
#define {N}_API_H
{_uncertified(N, name, certificate)}
#include "{name}.h"

#ifdef __cplusplus
extern "C" {{
#endif

#define {N}_NQ {n}
#define {N}_NU {n - 1}
#define {N}_NX {2 * n}
#define {N}_NXC {c.nxc}
#define {N}_DT {real(c.config.dt)}
#define {N}_T0 {real(w.t0)}
#define {N}_T_END {real(c.t_end)}
#define {N}_TF {real(w.tf)}

{limit_macros}{est_macros}
/* Plausibility bounds of x = [q; dq] (manifest.json, limits.plausible): beyond them E_RANGE. */
{range_macros}
#define {N}_OK 0
#define {N}_E_INPUT 1
#define {N}_E_TIME 2
#define {N}_E_OUTPUT 3
#define {N}_E_RANGE 4
#define {N}_E_NULL 5

#define {N}_CTRL_SZ_ARG {ctrl_work["arg"]}
#define {N}_CTRL_SZ_RES {ctrl_work["res"]}
#define {N}_CTRL_SZ_IW {ctrl_work["iw"]}
#define {N}_CTRL_SZ_W {ctrl_work["w"]}
#define {N}_PLANT_SZ_ARG {plant_work["arg"]}
#define {N}_PLANT_SZ_RES {plant_work["res"]}
#define {N}_PLANT_SZ_IW {plant_work["iw"]}
#define {N}_PLANT_SZ_W {plant_work["w"]}

/* One controller: its state xc (layout in manifest.json, "xc_layout") and work space. */
typedef struct {{
  casadi_real xc[{N}_NXC];
  casadi_real xc_next[{N}_NXC];
  casadi_real tau[{N}_NU];
{est_fields}  casadi_int iw[{N}_CTRL_SZ_IW];
  casadi_real w[{N}_CTRL_SZ_W];
}} {name}_ctrl;

/* Work space of the plant stepper (simulation only). */
typedef struct {{
  casadi_int iw[{N}_PLANT_SZ_IW];
  casadi_real w[{N}_PLANT_SZ_W];
}} {name}_plant;

/* Set the controller state to its initial value (controller_init). Returns {N}_OK, or
 * {N}_E_NULL for c == NULL. */
int {name}_ctrl_reset({name}_ctrl *c);

/* Reset, then start from the first measurement x[{N}_NX]: the reference model and the generator
 * start at the measured actuated positions and velocities (a bumpless start; the passive
 * reference model stays at the plan's start). Start a run with this: a rig at rest on a plan
 * whose initial velocity the design chose is taken to the plan by the outer loop. Returns
 * {N}_OK, {N}_E_INPUT for a non-finite x or {N}_E_RANGE for an implausible one (then the state
 * is only reset), or {N}_E_NULL. */
int {name}_ctrl_start({name}_ctrl *c, const casadi_real x[]);

/* One control period: measurement x[{N}_NX] at time t -> effort tau_a[{N}_NU]. */
int {name}_ctrl_step({name}_ctrl *c, const casadi_real x[], casadi_real t, casadi_real tau_a[]);
{est_decl}
/* One Euler-Maruyama step of {N}_DT of the nominal robot: x[{N}_NX], tau_a[{N}_NU],
 * dW[{N}_NQ] ~ N(0, {N}_DT I) -> x_next[{N}_NX]. Returns {N}_OK or {N}_E_INPUT/OUTPUT/NULL
 * (then x_next is left as it was). It is a simulator: it does not check plausibility. */
int {name}_plant_advance({name}_plant *p, const casadi_real x[], const casadi_real tau_a[],
                         const casadi_real dW[], casadi_real x_next[]);

#ifdef __cplusplus
}}
#endif

#endif /* {N}_API_H */
"""


def api_source(b) -> str:
    """``<name>_api.c``: the wrappers (finite checks, scratch step, copy on success)."""
    name = b.design.name
    N = _macro(name)
    c = b.controller
    start_copy = "".join(
        f"    c->xc[{c.block(pos).offset} + i] = x[i];\n"
        f"    c->xc[{c.block(vel).offset} + i] = x[{N}_NQ + i];\n"
        for pos, vel in (("q_m", "dq_m"), ("q_ad", "dq_ad")))
    x_min = ", ".join(f"{N}_X_MIN_{k}" for k in range(2 * b.dynamics.n))
    x_max = ", ".join(f"{N}_X_MAX_{k}" for k in range(2 * b.dynamics.n))
    est_reset = est_source = ""
    if b.estimator is not None:
        est_reset = "\n  memset(c->e, 0, sizeof c->e);\n  memset(c->x_hat, 0, sizeof c->x_hat);"
        est_source = f"""
int {name}_ctrl_step_q({name}_ctrl *c, const casadi_real q[], casadi_real t, casadi_real tau_a[]) {{
  const casadi_real *arg[{N}_CTRL_SZ_ARG];
  casadi_real *res[{N}_CTRL_SZ_RES];
  casadi_real x_hat[{N}_NX];
  int i, rc = {N}_OK;
  if (!c || !q || !tau_a) {{
    if (tau_a) for (i = 0; i < {N}_NU; ++i) tau_a[i] = 0;
    return {N}_E_NULL;
  }}
  if (!all_finite(q, {N}_NQ) || !isfinite(t)) {{
    rc = {N}_E_INPUT;
  }} else if (!in_range(q, x_min, x_max, {N}_NQ)) {{
    rc = {N}_E_RANGE;
  }} else {{
    arg[0] = c->e;
    arg[1] = q;
    res[0] = c->e_next;
    res[1] = x_hat;
    if ({name}_estimator_step(arg, res, c->iw, c->w, 0) != 0 || !all_finite(x_hat, {N}_NX)
        || !all_finite(c->e_next, {N}_NE)) {{
      rc = {N}_E_OUTPUT;
    }} else if (!in_range(x_hat, x_min, x_max, {N}_NX)) {{
      rc = {N}_E_RANGE;
    }} else {{
      rc = period(c, x_hat, t);
    }}
  }}
  if (rc != {N}_OK) {{
    /* a rejected sample restarts the estimator: the next one is taken at zero velocity, as
       after a reset, instead of being differenced against the last good one */
    if (rc == {N}_E_INPUT || rc == {N}_E_RANGE) memset(c->e, 0, sizeof c->e);
    for (i = 0; i < {N}_NU; ++i) tau_a[i] = 0;
    return rc;
  }}
  memcpy(c->xc, c->xc_next, sizeof c->xc);
  memcpy(c->e, c->e_next, sizeof c->e);
  memcpy(c->x_hat, x_hat, sizeof c->x_hat);
  for (i = 0; i < {N}_NU; ++i) tau_a[i] = c->tau[i];
  return {N}_OK;
}}

int {name}_ctrl_estimate(const {name}_ctrl *c, casadi_real x_hat[]) {{
  if (!c || !x_hat) return {N}_E_NULL;
  memcpy(x_hat, c->x_hat, sizeof c->x_hat);
  return {N}_OK;
}}
"""
    return f"""/* Typed C API of the pjnn_sym design '{name}': see {name}_api.h. */
#include <math.h>
#include <string.h>

#include "{name}_api.h"

#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "{name}_api.c needs IEEE semantics for its non-finite checks: compile it without -ffinite-math-only / -ffast-math"
#endif

static const casadi_real x_min[{N}_NX] = {{{x_min}}};
static const casadi_real x_max[{N}_NX] = {{{x_max}}};

static int all_finite(const casadi_real *v, int n) {{
  int i;
  for (i = 0; i < n; ++i) {{
    if (!isfinite(v[i])) return 0;
  }}
  return 1;
}}

static int in_range(const casadi_real *v, const casadi_real *lo, const casadi_real *hi, int n) {{
  int i;
  for (i = 0; i < n; ++i) {{
    if (v[i] < lo[i] || v[i] > hi[i]) return 0;
  }}
  return 1;
}}

int {name}_ctrl_reset({name}_ctrl *c) {{
  const casadi_real *arg[{N}_CTRL_SZ_ARG];
  casadi_real *res[{N}_CTRL_SZ_RES];
  if (!c) return {N}_E_NULL;
  arg[0] = 0;
  res[0] = c->xc;
  {name}_controller_init(arg, res, c->iw, c->w, 0);
  memset(c->xc_next, 0, sizeof c->xc_next);
  memset(c->tau, 0, sizeof c->tau);{est_reset}
  return {N}_OK;
}}

int {name}_ctrl_start({name}_ctrl *c, const casadi_real x[]) {{
  int i;
  if ({name}_ctrl_reset(c) != {N}_OK || !x) return {N}_E_NULL;
  if (!all_finite(x, {N}_NX)) return {N}_E_INPUT;
  if (!in_range(x, x_min, x_max, {N}_NX)) return {N}_E_RANGE;
  for (i = 0; i < {N}_NU; ++i) {{
{start_copy}  }}
  return {N}_OK;
}}

/* The controller's period at the measurement x into c->xc_next and c->tau; nonzero if t is
 * outside the range or the result is not finite (the state is not touched). */
static int period({name}_ctrl *c, const casadi_real x[], casadi_real t) {{
  const casadi_real *arg[{N}_CTRL_SZ_ARG];
  casadi_real *res[{N}_CTRL_SZ_RES];
  if (t < {N}_T0 || t > {N}_T_END) return {N}_E_TIME;
  arg[0] = c->xc;
  arg[1] = x;
  arg[2] = &t;
  res[0] = c->xc_next;
  res[1] = c->tau;
  if ({name}_controller_step(arg, res, c->iw, c->w, 0) != 0
      || !all_finite(c->xc_next, {N}_NXC) || !all_finite(c->tau, {N}_NU)) {{
    return {N}_E_OUTPUT;
  }}
  return {N}_OK;
}}

int {name}_ctrl_step({name}_ctrl *c, const casadi_real x[], casadi_real t, casadi_real tau_a[]) {{
  int i, rc;
  if (!c || !x || !tau_a) {{
    if (tau_a) for (i = 0; i < {N}_NU; ++i) tau_a[i] = 0;
    return {N}_E_NULL;
  }}
  if (!all_finite(x, {N}_NX) || !isfinite(t)) {{
    rc = {N}_E_INPUT;
  }} else if (!in_range(x, x_min, x_max, {N}_NX)) {{
    rc = {N}_E_RANGE;
  }} else {{
    rc = period(c, x, t);
  }}
  if (rc != {N}_OK) {{
    for (i = 0; i < {N}_NU; ++i) tau_a[i] = 0;
    return rc;
  }}
  memcpy(c->xc, c->xc_next, sizeof c->xc);
  for (i = 0; i < {N}_NU; ++i) tau_a[i] = c->tau[i];
  return {N}_OK;
}}
{est_source}
int {name}_plant_advance({name}_plant *p, const casadi_real x[], const casadi_real tau_a[],
                         const casadi_real dW[], casadi_real x_next[]) {{
  const casadi_real *arg[{N}_PLANT_SZ_ARG];
  casadi_real *res[{N}_PLANT_SZ_RES];
  casadi_real out[{N}_NX];
  if (!p || !x || !tau_a || !dW || !x_next) return {N}_E_NULL;
  if (!all_finite(x, {N}_NX) || !all_finite(tau_a, {N}_NU) || !all_finite(dW, {N}_NQ)) {{
    return {N}_E_INPUT;
  }}
  arg[0] = x;
  arg[1] = tau_a;
  arg[2] = dW;
  res[0] = out;
  if ({name}_plant_step(arg, res, p->iw, p->w, 0) != 0 || !all_finite(out, {N}_NX)) {{
    return {N}_E_OUTPUT;
  }}
  memcpy(x_next, out, sizeof out);
  return {N}_OK;
}}
"""


def demo_columns(n: int) -> list[str]:
    """The header of the demo's CSV for ``n`` joints: t, the state x, the effort tau_a."""
    return ["t"] + [f"x{i}" for i in range(2 * n)] + [f"tau{i}" for i in range(n - 1)]


def demo_source(b) -> str:
    """``<name>_demo.c``: the closed loop in C, CSV out, exit 1 if the passive joint falls."""
    name = b.design.name
    N = _macro(name)
    ref = b.design.reference
    n = b.dynamics.n
    x0 = ", ".join(repr(float(v)) for v in rig_start(b.plan, ref.dq0))
    steps = int(round(min(DEMO_SECONDS, b.controller.t_end - ref.weights.t0)
                      / b.design.controller.dt))
    return f"""/* Closed-loop demo of the pjnn_sym design '{name}': the plant ({name}_plant_advance) under
 * the controller ({name}_ctrl_step), noise dW ~ N(0, dt I) from a built-in PRNG (xorshift64*
 * and Box-Muller, in double so that the sequence is the same in every build).
 *
 * usage: {name}_demo [CSV] [STEPS] [SEED] [PASSIVE_START] [PASSIVE_START_VELOCITY]
 * Writes t, x, tau_a per period to CSV (default {name}_demo.csv); exits 1 if the passive joint
 * reaches |q_b| >= {FALL_ANGLE} rad or a value turns non-finite, 2 on a usage or I/O error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "{name}_api.h"

typedef unsigned long long u64;

static u64 next_u64(u64 *s) {{
  *s ^= *s >> 12;
  *s ^= *s << 25;
  *s ^= *s >> 27;
  return *s * 2685821657736338717ULL;
}}

/* uniform in (0, 1] with 53 random bits */
static double uniform(u64 *s) {{
  return ((double)(next_u64(s) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}}

/* two independent N(0, 1) samples (Box-Muller) */
static void gaussian_pair(u64 *s, double out[2]) {{
  double r = sqrt(-2.0 * log(uniform(s)));
  double phi = 6.283185307179586 * uniform(s);
  out[0] = r * cos(phi);
  out[1] = r * sin(phi);
}}

int main(int argc, char **argv) {{
  const char *path = argc > 1 ? argv[1] : "{name}_demo.csv";
  long steps = argc > 2 ? atol(argv[2]) : {steps}L;
  u64 state = argc > 3 ? (u64)strtoull(argv[3], 0, 10) : {DEMO_SEED}ULL;
  {name}_ctrl ctrl;   /* on the stack: the generated code has no writable globals */
  {name}_plant plant;
  casadi_real x[{N}_NX] = {{{x0}}};
  casadi_real x_next[{N}_NX], tau[{N}_NU], dW[{N}_NQ];
  double pair[2];
  double peak = 0.0;
  long k;
  int i, have = 0, rc;
  FILE *csv;
  long last = (long)(((double){N}_T_END - (double){N}_T0) / (double){N}_DT) + 1;
  if (steps < 1 || steps > last) {{
    fprintf(stderr, "{name}_demo: STEPS must be in [1, %ld]\\n", last);
    return 2;
  }}
  if (state == 0) state = 1;
  if (argc > 4) x[{N}_NQ - 1] = (casadi_real)atof(argv[4]);
  if (argc > 5) x[{N}_NX - 1] = (casadi_real)atof(argv[5]);
  csv = fopen(path, "w");
  if (!csv) {{
    fprintf(stderr, "{name}_demo: cannot write %s\\n", path);
    return 2;
  }}
  fprintf(csv, "{','.join(demo_columns(n))}\\n");
  {name}_ctrl_start(&ctrl, x);
  for (k = 0; k < steps; ++k) {{
    casadi_real t = (casadi_real)((double){N}_T0 + (double)k * (double){N}_DT);
    rc = {name}_ctrl_step(&ctrl, x, t, tau);
    if (rc != {N}_OK) {{
      fprintf(stderr, "{name}_demo: ctrl_step returned %d at t = %g s\\n", rc, (double)t);
      fclose(csv);
      return 1;
    }}
    for (i = 0; i < {N}_NQ; ++i) {{
      if (!have) {{
        gaussian_pair(&state, pair);
        have = 2;
      }}
      dW[i] = (casadi_real)(sqrt((double){N}_DT) * pair[2 - have]);
      --have;
    }}
    fprintf(csv, "%.17g", (double)t);
    for (i = 0; i < {N}_NX; ++i) fprintf(csv, ",%.17g", (double)x[i]);
    for (i = 0; i < {N}_NU; ++i) fprintf(csv, ",%.17g", (double)tau[i]);
    fprintf(csv, "\\n");
    if ({name}_plant_advance(&plant, x, tau, dW, x_next) != {N}_OK) {{
      fprintf(stderr, "{name}_demo: the plant state turned non-finite at t = %g s\\n", (double)t);
      fclose(csv);
      return 1;
    }}
    for (i = 0; i < {N}_NX; ++i) x[i] = x_next[i];
    if (fabs((double)x[{N}_NQ - 1]) > peak) peak = fabs((double)x[{N}_NQ - 1]);
    if (peak >= {FALL_ANGLE}) {{
      fprintf(stderr, "{name}_demo: the passive joint fell (|q_b| = %g rad) at t = %g s\\n",
              peak, (double)t);
      fclose(csv);
      return 1;
    }}
  }}
  fclose(csv);
  printf("{name}_demo: %ld periods, peak |q_b| = %.4g rad, wrote %s\\n", steps, peak, path);
  return 0;
}}
"""


def demo_increments(steps: int, n: int, dt: float, seed: int = DEMO_SEED) -> np.ndarray:
    """The demo's ``dW`` (``(steps, n)``), reproduced bit for bit in Python (same xorshift64*,
    same Box–Muller, same libm)."""
    import math

    mask = (1 << 64) - 1
    state = seed or 1

    def next_u64() -> int:
        nonlocal state
        state ^= state >> 12
        state ^= (state << 25) & mask
        state ^= state >> 27
        return (state * 2685821657736338717) & mask

    def uniform() -> float:
        return ((next_u64() >> 11) + 1.0) * (1.0 / 9007199254740992.0)

    out = np.empty((steps, n))
    pair: list[float] = []
    root = math.sqrt(dt)
    for k in range(steps):
        for i in range(n):
            if not pair:
                r = math.sqrt(-2.0 * math.log(uniform()))
                phi = 6.283185307179586 * uniform()
                pair = [r * math.sin(phi), r * math.cos(phi)]  # popped from the end: cos first
            out[k, i] = root * pair.pop()
    return out


def cmakelists(name: str) -> str:
    """A CMakeLists.txt usable standalone or through ``add_subdirectory``."""
    return f"""# Generated by pjnn_sym for design '{name}'. Use it standalone or from a firmware project:
#   add_subdirectory(path/to/{name})
#   target_link_libraries(your_target PRIVATE {name})
# Single precision: set CASADI_REAL_FLOAT=ON (casadi_real = float and casadi_int = int for {name}
# and its users: CasADi's table lookup converts a real to casadi_int, which for long long goes
# through double arithmetic on a single-precision FPU). The demo is built only when this folder
# is the top-level project and not cross-compiling.
cmake_minimum_required(VERSION 3.13)
project({name} C)

if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR AND NOT CMAKE_CROSSCOMPILING)
  set(_{name}_demo_default ON)
else()
  set(_{name}_demo_default OFF)
endif()
option({_macro(name)}_BUILD_DEMO "build the closed-loop demo {name}_demo" ${{_{name}_demo_default}})
option(CASADI_REAL_FLOAT "compile {name} with casadi_real = float, casadi_int = int" OFF)

add_library({name} STATIC {name}.c {name}_api.c)
target_include_directories({name} PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})
set_target_properties({name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
if(CASADI_REAL_FLOAT)
  target_compile_definitions({name} PUBLIC casadi_real=float casadi_int=int)
endif()
if(NOT MSVC)
  target_link_libraries({name} PUBLIC m)
endif()

if({_macro(name)}_BUILD_DEMO)
  add_executable({name}_demo {name}_demo.c)
  target_link_libraries({name}_demo PRIVATE {name})
  set_target_properties({name}_demo PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  enable_testing()
  add_test(NAME {name}_closed_loop COMMAND {name}_demo ${{CMAKE_CURRENT_BINARY_DIR}}/{name}_demo.csv)
endif()
"""
