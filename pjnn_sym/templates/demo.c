/* Closed-loop demo of the pjnn_sym design '@NAME@': the plant (@NAME@_plant_advance) under
 * the controller (@NAME@_ctrl_step), noise dW ~ N(0, dt I) from a built-in PRNG (xorshift64*
 * and Box-Muller, in double so that the sequence is the same in every build).
 *
 * usage: @NAME@_demo [CSV] [STEPS] [SEED] [PASSIVE_START] [PASSIVE_START_VELOCITY]
 * Writes t, x, tau_a per period to CSV (default @NAME@_demo.csv); exits 1 if the passive joint
 * reaches |q_b| >= @FALL_ANGLE@ rad or a value turns non-finite, 2 on a usage or I/O error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "@NAME@_api.h"

typedef unsigned long long u64;

static u64 next_u64(u64 *s) {
  *s ^= *s >> 12;
  *s ^= *s << 25;
  *s ^= *s >> 27;
  return *s * 2685821657736338717ULL;
}

/* uniform in (0, 1] with 53 random bits */
static double uniform(u64 *s) {
  return ((double)(next_u64(s) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

/* two independent N(0, 1) samples (Box-Muller) */
static void gaussian_pair(u64 *s, double out[2]) {
  double r = sqrt(-2.0 * log(uniform(s)));
  double phi = 6.283185307179586 * uniform(s);
  out[0] = r * cos(phi);
  out[1] = r * sin(phi);
}

int main(int argc, char **argv) {
  const char *path = argc > 1 ? argv[1] : "@NAME@_demo.csv";
  long steps = argc > 2 ? atol(argv[2]) : @STEPS@L;
  u64 state = argc > 3 ? (u64)strtoull(argv[3], 0, 10) : @SEED@ULL;
  @NAME@_ctrl ctrl;   /* on the stack: the generated code has no writable globals */
  @NAME@_plant plant;
  casadi_real x[@MACRO@_NX] = {@X_START@};
  casadi_real x_next[@MACRO@_NX], tau[@MACRO@_NU], dW[@MACRO@_NQ];
  double pair[2];
  double peak = 0.0;
  long k;
  int i, have = 0, rc;
  FILE *csv;
  if (steps < 1) {
    fprintf(stderr, "@NAME@_demo: STEPS must be at least 1\n");
    return 2;
  }
  if (state == 0) state = 1;
  if (argc > 4) x[@MACRO@_NQ - 1] = (casadi_real)atof(argv[4]);
  if (argc > 5) x[@MACRO@_NX - 1] = (casadi_real)atof(argv[5]);
  csv = fopen(path, "w");
  if (!csv) {
    fprintf(stderr, "@NAME@_demo: cannot write %s\n", path);
    return 2;
  }
  fprintf(csv, "@COLUMNS@\n");
  @NAME@_ctrl_start(&ctrl, x);
  for (k = 0; k < steps; ++k) {
    double t = (double)@MACRO@_T0 + (double)k * (double)@MACRO@_DT;
    rc = @NAME@_ctrl_step(&ctrl, x, (@NAME@_tick)k, tau);
    if (rc != @MACRO@_OK) {
      fprintf(stderr, "@NAME@_demo: ctrl_step returned %d at t = %g s\n", rc, t);
      fclose(csv);
      return 1;
    }
    for (i = 0; i < @MACRO@_NQ; ++i) {
      if (!have) {
        gaussian_pair(&state, pair);
        have = 2;
      }
      dW[i] = (casadi_real)(sqrt((double)@MACRO@_DT) * pair[2 - have]);
      --have;
    }
    fprintf(csv, "%.17g", t);
    for (i = 0; i < @MACRO@_NX; ++i) fprintf(csv, ",%.17g", (double)x[i]);
    for (i = 0; i < @MACRO@_NU; ++i) fprintf(csv, ",%.17g", (double)tau[i]);
    fprintf(csv, "\n");
    if (@NAME@_plant_advance(&plant, x, tau, dW, x_next) != @MACRO@_OK) {
      fprintf(stderr, "@NAME@_demo: the plant state turned non-finite at t = %g s\n", t);
      fclose(csv);
      return 1;
    }
    for (i = 0; i < @MACRO@_NX; ++i) x[i] = x_next[i];
    if (fabs((double)x[@MACRO@_NQ - 1]) > peak) peak = fabs((double)x[@MACRO@_NQ - 1]);
    if (peak >= @FALL_ANGLE@) {
      fprintf(stderr, "@NAME@_demo: the passive joint fell (|q_b| = %g rad) at t = %g s\n",
              peak, t);
      fclose(csv);
      return 1;
    }
  }
  fclose(csv);
  printf("@NAME@_demo: %ld periods, peak |q_b| = %.4g rad, wrote %s\n", steps, peak, path);
  return 0;
}
