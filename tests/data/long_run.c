/* A long closed loop of a generated folder's typed C API on its own plant (plant_advance, the
   design's noise from xorshift64* and Box-Muller): one line per minute with the passive joint's
   RMS from its target (after the first 5 s), the first joint's peak |q| and the peak |tau|.
   Arguments: minutes, seed, 1 for ctrl_step_q (the positions only; started by ctrl_start_q).
   Rendered by tests/test_continuous.py (@NAME@, @MACRO@, @X_START@, @TARGET@ of t). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "@NAME@_api.h"

typedef unsigned long long u64;
static u64 next(u64 *s) { *s ^= *s >> 12; *s ^= *s << 25; *s ^= *s >> 27; return *s * 2685821657736338717ULL; }
static double uniform(u64 *s) { return ((double)(next(s) >> 11) + 1.0) * (1.0 / 9007199254740992.0); }

int main(int argc, char **argv) {
  long minutes = argc > 1 ? atol(argv[1]) : 5;
  u64 state = argc > 2 ? strtoull(argv[2], 0, 10) : 7;
  int use_q = argc > 3 ? atoi(argv[3]) : 0;
  static @NAME@_ctrl ctrl;
  @NAME@_plant plant;
  casadi_real x[@MACRO@_NX] = {@X_START@}, x_next[@MACRO@_NX], tau[@MACRO@_NU], dW[@MACRO@_NQ];
  long per_minute = (long)(60.0 / (double)@MACRO@_DT + 0.5), k, steps = minutes * per_minute;
  double sum2 = 0.0, peak_q0 = 0.0, peak_tau = 0.0;
  long count = 0;
  int i, rc;
  rc = use_q ? @NAME@_ctrl_start_q(&ctrl, x) : @NAME@_ctrl_start(&ctrl, x);
  if (rc) { fprintf(stderr, "start %d\n", rc); return 2; }
  for (k = 0; k < steps; ++k) {
    double t = (double)k * (double)@MACRO@_DT, e;
    if (use_q) {
      casadi_real q[@MACRO@_NQ];
      for (i = 0; i < @MACRO@_NQ; ++i) q[i] = x[i];
      rc = @NAME@_ctrl_step_q(&ctrl, q, (@NAME@_tick)k, tau);
    } else {
      rc = @NAME@_ctrl_step(&ctrl, x, (@NAME@_tick)k, tau);
    }
    if (rc) { printf("FAIL rc %d at t %.3f\n", rc, t); return 1; }
    for (i = 0; i < @MACRO@_NQ; ++i) {
      double r = sqrt(-2.0 * log(uniform(&state))), phi = 6.283185307179586 * uniform(&state);
      dW[i] = (casadi_real)(sqrt((double)@MACRO@_DT) * r * cos(phi));
    }
    if (@NAME@_plant_advance(&plant, x, tau, dW, x_next)) { printf("FAIL plant at %.3f\n", t); return 1; }
    for (i = 0; i < @MACRO@_NX; ++i) x[i] = x_next[i];
    t += (double)@MACRO@_DT;
    e = (double)x[@MACRO@_NQ - 1] - (@TARGET@);
    if (t >= 5.0 || k >= per_minute) { sum2 += e * e; ++count; }
    if (fabs((double)x[0]) > peak_q0) peak_q0 = fabs((double)x[0]);
    if (fabs((double)tau[0]) > peak_tau) peak_tau = fabs((double)tau[0]);
    if (fabs((double)x[@MACRO@_NQ - 1]) > 0.5) { printf("FELL at %.3f\n", t); return 1; }
    if ((k + 1) % per_minute == 0) {
      printf("minute %ld rms %.6e peak_q0 %.4f peak_tau %.3f\n", (k + 1) / per_minute, sqrt(sum2 / (double)count), peak_q0, peak_tau);
      sum2 = 0.0; count = 0; peak_q0 = 0.0; peak_tau = 0.0;
    }
  }
  return 0;
}
