/* Typed C API of the pjnn_sym design '@NAME@' (C99, no heap, no global state).
 *
 * x = [q; dq] (SI units, angles in rad), actuated joints first, the passive joint last.
 * Run: @NAME@_ctrl_start(&c, x) with the first measurement, then one @NAME@_ctrl_step per control
 * period @MACRO@_DT with the tick k, t = @MACRO@_T0 + k @MACRO@_DT (k increasing: the period's count, not a
 * float seconds counter). A controller that was only reset (or zeroed) is not started: its
 * steps return @MACRO@_E_START with zero effort. The controller runs for as long as it is called: up
 * to about tick @MACRO@_K_SWITCH (t = @MACRO@_T_SWITCH, where the finite-horizon LQR gains are still at
 * their steady state) it reads the tabulated LQR; past it, its continuation (@CONTINUATION_DOC@;
 * at the switch the two differ by the jump in manifest.json, controller.time).
 * Return codes: @MACRO@_OK = 0; @MACRO@_E_INPUT: x not finite; @MACRO@_E_RANGE: a component of x
 * outside its plausibility bound [@MACRO@_X_MIN_<k>, @MACRO@_X_MAX_<k>] (a sample the rig cannot
 * produce: a glitch, a wrong unit, a wrapped counter); @MACRO@_E_TIME: a tick that is not after the
 * last one stepped; @MACRO@_E_START: not started (ctrl_start first); @MACRO@_E_OUTPUT: the step would
 * produce a non-finite value; @MACRO@_E_NULL: a NULL argument. On any nonzero code tau_a is set to
 * 0 (if it is not NULL) and the controller state is left untouched.
 * Zero effort on a rejected sample is this API's choice; an integrator who prefers to hold the
 * last torque keeps the last tau_a returned with @MACRO@_OK and applies it instead (bounded in time
 * by the application's safety layer). Several @NAME@_ctrl in one process are independent.
 * A skipped tick (k jumping by more than one) moves the tables and the target on by the ticks
 * skipped, the controller's own models by one period.
@LIMITS_DOC@ * Every translation unit must see the same casadi_real and casadi_int (the struct layout
 * depends on them); @NAME@_api.c must not be compiled with -ffinite-math-only (-ffast-math).
 */
#ifndef @MACRO@_API_H
#define @MACRO@_API_H
@UNCERTIFIED@
#include <stdint.h>

#include "@NAME@.h"

#ifdef __cplusplus
extern "C" {
#endif

#define @MACRO@_NQ @NQ@
#define @MACRO@_NU @NU@
#define @MACRO@_NX @NX@
#define @MACRO@_NXC @NXC@
#define @MACRO@_DT @DT@
#define @MACRO@_T0 @T_START@
#define @MACRO@_K_SWITCH UINT64_C(@K_SWITCH@)
#define @MACRO@_T_SWITCH @T_SWITCH@
#define @MACRO@_PERIOD @PERIOD@ /* @PERIOD_DOC@ */
#define @MACRO@_TF @T_FINAL@

@LIMIT_MACROS@@EST_MACROS@
/* Plausibility bounds of x = [q; dq] (manifest.json, limits.plausible): beyond them E_RANGE. */
@RANGE_MACROS@
#define @MACRO@_OK 0
#define @MACRO@_E_INPUT 1
#define @MACRO@_E_TIME 2
#define @MACRO@_E_OUTPUT 3
#define @MACRO@_E_RANGE 4
#define @MACRO@_E_NULL 5
#define @MACRO@_E_START 6

/* The control period's count since @MACRO@_T0 (t = @MACRO@_T0 + k @MACRO@_DT). */
typedef uint64_t @NAME@_tick;

#define @MACRO@_CTRL_SZ_ARG @CTRL_SZ_ARG@
#define @MACRO@_CTRL_SZ_RES @CTRL_SZ_RES@
#define @MACRO@_CTRL_SZ_IW @CTRL_SZ_IW@
#define @MACRO@_CTRL_SZ_W @CTRL_SZ_W@
#define @MACRO@_PLANT_SZ_ARG @PLANT_SZ_ARG@
#define @MACRO@_PLANT_SZ_RES @PLANT_SZ_RES@
#define @MACRO@_PLANT_SZ_IW @PLANT_SZ_IW@
#define @MACRO@_PLANT_SZ_W @PLANT_SZ_W@

/* One controller: its state xc (layout in manifest.json, "xc_layout") and work space. */
typedef struct {
  casadi_real xc[@MACRO@_NXC];
  casadi_real xc_next[@MACRO@_NXC];
  casadi_real tau[@MACRO@_NU];
@EST_FIELDS@  uint64_t tick;   /* the last tick stepped */
  uint32_t run;    /* started or stepping (magic values); anything else: not started */
  casadi_int iw[@MACRO@_CTRL_SZ_IW];
  casadi_real w[@MACRO@_CTRL_SZ_W];
} @NAME@_ctrl;

/* Work space of the plant stepper (simulation only). */
typedef struct {
  casadi_int iw[@MACRO@_PLANT_SZ_IW];
  casadi_real w[@MACRO@_PLANT_SZ_W];
} @NAME@_plant;

/* Set the controller state to its initial value (controller_init), not started: its steps
 * return @MACRO@_E_START until @NAME@_ctrl_start. Returns @MACRO@_OK, or @MACRO@_E_NULL for c == NULL. */
int @NAME@_ctrl_reset(@NAME@_ctrl *c);

/* Reset, then start from the first measurement x[@MACRO@_NX] (controller_start): the reference
 * model and the generator start at the measured actuated positions and velocities (a bumpless
 * start; the passive reference model stays at the plan's start). A rig at rest on a plan whose
 * initial velocity the design chose is taken to the plan by the outer loop. The first step
 * after a start may take any tick. Returns @MACRO@_OK, @MACRO@_E_INPUT for a non-finite x or
 * @MACRO@_E_RANGE for an implausible one (then the controller is reset, not started), or
 * @MACRO@_E_NULL. */
int @NAME@_ctrl_start(@NAME@_ctrl *c, const casadi_real x[]);

/* One control period: measurement x[@MACRO@_NX] at tick k -> effort tau_a[@MACRO@_NU]. */
int @NAME@_ctrl_step(@NAME@_ctrl *c, const casadi_real x[], @NAME@_tick k, casadi_real tau_a[]);
@EST_DECL@
/* One Euler-Maruyama step of @MACRO@_DT of the nominal robot: x[@MACRO@_NX], tau_a[@MACRO@_NU],
 * dW[@MACRO@_NQ] ~ N(0, @MACRO@_DT I) -> x_next[@MACRO@_NX]. Returns @MACRO@_OK or @MACRO@_E_INPUT/OUTPUT/NULL
 * (then x_next is left as it was). It is a simulator: it does not check plausibility. */
int @NAME@_plant_advance(@NAME@_plant *p, const casadi_real x[], const casadi_real tau_a[],
                         const casadi_real dW[], casadi_real x_next[]);

#ifdef __cplusplus
}
#endif

#endif /* @MACRO@_API_H */
