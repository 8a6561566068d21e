/* Typed C API of the pjnn_sym design '@NAME@': see @NAME@_api.h. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "@NAME@_api.h"

#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "@NAME@_api.c needs IEEE semantics for its non-finite checks: compile it without -ffinite-math-only / -ffast-math"
#endif

static const casadi_real x_min[@MACRO@_NX] = {@X_MIN@};
static const casadi_real x_max[@MACRO@_NX] = {@X_MAX@};

/* c->run: a started controller holds one of these; anything else (a reset, a zeroed or an
   uninitialised struct) is not started */
#define RUN_STARTED UINT32_C(0x53545254)
#define RUN_STEPPING UINT32_C(0x53544550)

static int all_finite(const casadi_real *v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(v[i])) return 0;
  }
  return 1;
}

static int in_range(const casadi_real *v, const casadi_real *lo, const casadi_real *hi, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (v[i] < lo[i] || v[i] > hi[i]) return 0;
  }
  return 1;
}

/* the controller's time for tick k (t = T0 + k DT): t itself up to the switch, then the
   continuation's (manifest.json, controller.time); exact for any k: the phase is an integer
   remainder, never a float seconds counter */
static casadi_real table_time(uint64_t k) {
@TIME_BODY@}

int @NAME@_ctrl_reset(@NAME@_ctrl *c) {
  const casadi_real *arg[@MACRO@_CTRL_SZ_ARG];
  casadi_real *res[@MACRO@_CTRL_SZ_RES];
  if (!c) return @MACRO@_E_NULL;
  arg[0] = 0;
  res[0] = c->xc;
  @NAME@_controller_init(arg, res, c->iw, c->w, 0);
  memset(c->xc_next, 0, sizeof c->xc_next);
  memset(c->tau, 0, sizeof c->tau);
  c->tick = 0;
  c->run = 0;
@EST_RESET@  return @MACRO@_OK;
}

int @NAME@_ctrl_start(@NAME@_ctrl *c, const casadi_real x[]) {
  const casadi_real *arg[@MACRO@_CTRL_SZ_ARG];
  casadi_real *res[@MACRO@_CTRL_SZ_RES];
  if (@NAME@_ctrl_reset(c) != @MACRO@_OK || !x) return @MACRO@_E_NULL;
  if (!all_finite(x, @MACRO@_NX)) return @MACRO@_E_INPUT;
  if (!in_range(x, x_min, x_max, @MACRO@_NX)) return @MACRO@_E_RANGE;
  arg[0] = x;
  res[0] = c->xc;
  if (@NAME@_controller_start(arg, res, c->iw, c->w, 0) != 0) return @MACRO@_E_OUTPUT;
  c->run = RUN_STARTED;
  return @MACRO@_OK;
}

/* the status of a step at tick k before any computation: E_START unless started, E_TIME
   unless k is after the last tick stepped */
static int ready(const @NAME@_ctrl *c, uint64_t k) {
  if (c->run == RUN_STEPPING) return k > c->tick ? @MACRO@_OK : @MACRO@_E_TIME;
  return c->run == RUN_STARTED ? @MACRO@_OK : @MACRO@_E_START;
}

/* The controller's period at the measurement x and tick k into c->xc_next and c->tau; nonzero if
   the result is not finite (the state is not touched). */
static int period(@NAME@_ctrl *c, const casadi_real x[], uint64_t k) {
  const casadi_real *arg[@MACRO@_CTRL_SZ_ARG];
  casadi_real *res[@MACRO@_CTRL_SZ_RES];
  casadi_real t = table_time(k);
  arg[0] = c->xc;
  arg[1] = x;
  arg[2] = &t;
  res[0] = c->xc_next;
  res[1] = c->tau;
  if (@NAME@_controller_step(arg, res, c->iw, c->w, 0) != 0
      || !all_finite(c->xc_next, @MACRO@_NXC) || !all_finite(c->tau, @MACRO@_NU)) {
    return @MACRO@_E_OUTPUT;
  }
  return @MACRO@_OK;
}

/* a successful period: its state and tick become the controller's */
static void commit(@NAME@_ctrl *c, uint64_t k, casadi_real tau_a[]) {
  int i;
  memcpy(c->xc, c->xc_next, sizeof c->xc);
  c->tick = k;
  c->run = RUN_STEPPING;
  for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = c->tau[i];
}

int @NAME@_ctrl_step(@NAME@_ctrl *c, const casadi_real x[], @NAME@_tick k, casadi_real tau_a[]) {
  int i, rc;
  if (!c || !x || !tau_a) {
    if (tau_a) for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = 0;
    return @MACRO@_E_NULL;
  }
  rc = ready(c, k);
  if (rc == @MACRO@_OK) {
    if (!all_finite(x, @MACRO@_NX)) {
      rc = @MACRO@_E_INPUT;
    } else if (!in_range(x, x_min, x_max, @MACRO@_NX)) {
      rc = @MACRO@_E_RANGE;
    } else {
      rc = period(c, x, k);
    }
  }
  if (rc != @MACRO@_OK) {
    for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = 0;
    return rc;
  }
  commit(c, k, tau_a);
  return @MACRO@_OK;
}
@EST_SOURCE@
int @NAME@_plant_advance(@NAME@_plant *p, const casadi_real x[], const casadi_real tau_a[],
                         const casadi_real dW[], casadi_real x_next[]) {
  const casadi_real *arg[@MACRO@_PLANT_SZ_ARG];
  casadi_real *res[@MACRO@_PLANT_SZ_RES];
  casadi_real out[@MACRO@_NX];
  if (!p || !x || !tau_a || !dW || !x_next) return @MACRO@_E_NULL;
  if (!all_finite(x, @MACRO@_NX) || !all_finite(tau_a, @MACRO@_NU) || !all_finite(dW, @MACRO@_NQ)) {
    return @MACRO@_E_INPUT;
  }
  arg[0] = x;
  arg[1] = tau_a;
  arg[2] = dW;
  res[0] = out;
  if (@NAME@_plant_step(arg, res, p->iw, p->w, 0) != 0 || !all_finite(out, @MACRO@_NX)) {
    return @MACRO@_E_OUTPUT;
  }
  memcpy(x_next, out, sizeof out);
  return @MACRO@_OK;
}
