/* pjnn_sym batch runner: a block of paths of the closed loop, the controller's step then the
   parametric Euler-Maruyama plant step, with Gaussian increments from a counter-based generator
   (the increments of path i depend only on (seed, i) and the step, never on the block).
   Rendered by pjnn_sym.runner for one controller; host-side tooling, not part of a generated
   folder. C99, no heap, no writable globals. */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "@HEADER@"

#define NX @NX@
#define NQ (NX / 2)
#define NXC @NXC@
#define NA @NA@
#define NW @NW@
#define NP @NP@
#define NM @NM@
#define SZ_ARG @SZ_ARG@
#define SZ_RES @SZ_RES@
#define SZ_IW @SZ_IW@
#define SZ_W @SZ_W@
/* what the controller sees (SENSE 1): encoder positions res * round(q / res) where res > 0,
   delay periods of measurement delay (a run's argument, at most MAX_DELAY), then ESTIMATOR
   (state NE) from the positions, or the velocities as measured where NE = 0 */
#define SENSE @SENSE@
#define MAX_DELAY @MAX_DELAY@
#define NE @NE@
/* the rig (a run's arguments): a first-order actuator lag per actuated joint, tau_act +=
   alpha (tau - tau_act) each period (alpha = 1 - exp(-dt / T); 1: no lag), the actuator at 0 at
   the start; and a sample-time jitter: with jitter > 0 the plant advances each period by
   dt (1 + jitter (2 u - 1)), u uniform from the Philox block at counter (step, path,
   JITTER_BLOCK, 0), by setting the plant's last parameter (its step scale) and drawing the
   increment with that step */
#define JITTER_BLOCK UINT64_C(0x6A6974746572)
/* per path: fell, fell_at, rms, peak_effort, peak_qb, steps run, then min and max of every joint,
   then the peak |tau| of every actuated joint */
#define NMET (6 + 2 * NQ + NA)

/* Philox4x64-10 (Salmon, Moraes, Dror, Shaw, SC'11), as numpy.random.Philox computes it */
#define PHILOX_M0 UINT64_C(0xD2E7470EE14C6C93)
#define PHILOX_M1 UINT64_C(0xCA5A826395121157)
#define PHILOX_W0 UINT64_C(0x9E3779B97F4A7C15)
#define PHILOX_W1 UINT64_C(0xBB67AE8584CAA73B)
#define STREAM UINT64_C(@STREAM@)

#if defined(__SIZEOF_INT128__) && !defined(PJNN_PORTABLE_MULHI)
__extension__ typedef unsigned __int128 pjnn_u128;  /* one 64x64 -> 128 multiply */
static void mulhilo(uint64_t a, uint64_t b, uint64_t* hi, uint64_t* lo) {
  pjnn_u128 product = (pjnn_u128)a * b;
  *hi = (uint64_t)(product >> 64);
  *lo = (uint64_t)product;
}
#else
static void mulhilo(uint64_t a, uint64_t b, uint64_t* hi, uint64_t* lo) {
  const uint64_t mask = UINT64_C(0xffffffff);
  uint64_t a_lo = a & mask, a_hi = a >> 32, b_lo = b & mask, b_hi = b >> 32;
  uint64_t lo_lo = a_lo * b_lo, hi_lo = a_hi * b_lo, lo_hi = a_lo * b_hi, hi_hi = a_hi * b_hi;
  uint64_t cross = (lo_lo >> 32) + (hi_lo & mask) + lo_hi;
  *hi = (hi_lo >> 32) + (cross >> 32) + hi_hi;
  *lo = (cross << 32) | (lo_lo & mask);
}
#endif

void pjnn_philox(const uint64_t* counter, const uint64_t* key, uint64_t* out) {
  uint64_t c0 = counter[0], c1 = counter[1], c2 = counter[2], c3 = counter[3];
  uint64_t k0 = key[0], k1 = key[1];
  int round;
  for (round = 0; round < 10; ++round) {
    uint64_t hi0, lo0, hi1, lo1;
    mulhilo(PHILOX_M0, c0, &hi0, &lo0);
    mulhilo(PHILOX_M1, c2, &hi1, &lo1);
    c0 = hi1 ^ c1 ^ k0;
    c1 = lo1;
    c2 = hi0 ^ c3 ^ k1;
    c3 = lo0;
    k0 += PHILOX_W0;
    k1 += PHILOX_W1;
  }
  out[0] = c0; out[1] = c1; out[2] = c2; out[3] = c3;
}

/* count standard normals of (seed, path, step): Box-Muller on Philox blocks at the counters
   (step, path, block, 0) and the key (seed, STREAM); u0 in (0, 1], u1 in [0, 1) */
void pjnn_normals(uint64_t seed, uint64_t path, uint64_t step, int count, double* z) {
  const double unit = 1.0 / 9007199254740992.0, two_pi = 6.283185307179586;
  int j, m;
  for (j = 0; j < count; j += 4) {
    uint64_t counter[4], key[2], r[4];
    counter[0] = step; counter[1] = path; counter[2] = (uint64_t)(j / 4); counter[3] = 0;
    key[0] = seed; key[1] = STREAM;
    pjnn_philox(counter, key, r);
    for (m = 0; m < 4 && j + m < count; m += 2) {
      double u0 = (double)((r[m] >> 11) + 1) * unit, u1 = (double)(r[m + 1] >> 11) * unit;
      double radius = sqrt(-2.0 * log(u0));
      z[j + m] = radius * cos(two_pi * u1);
      if (j + m + 1 < count) z[j + m + 1] = radius * sin(two_pi * u1);
    }
  }
}

#if SENSE
static const double RESOLUTION[NQ] = {@RESOLUTION@};
#endif

int pjnn_sizes(int64_t* out) {
  out[0] = NX; out[1] = NXC; out[2] = NA; out[3] = NW; out[4] = NP; out[5] = NM; out[6] = NMET;
  return 0;
}

/* Run paths first_path ... first_path + paths - 1 from t0 for steps periods of dt.
   x0: (paths, NX) initial plant states; xc0: (NXC) initial controller state; p: (NP) plant
   parameters; scale: (NW) multiplies each increment; dW: NULL (the counter-based increments)
   or (paths, steps, NW) increments; alpha: (NA) actuator lag factors; delay: measurement
   delay in periods (0 ... MAX_DELAY, 0 without SENSE); jitter: in [0, 0.5), 0 without a step
   scale parameter; q_bd: (steps + 1) passive-joint target at the samples;
   samples win_lo ... win_hi (inclusive) form the RMS window; a path falls at the first sample
   with |q_b| >= fall_angle or q_b not finite, and stops there if stop_on_fall.
   metrics: (paths, NMET). x_rec (paths, steps + 1, NX), tau_rec (paths, steps, NA), sig_rec
   (paths, steps, NM) and snap_rec (paths, 1 + steps / snap_every, NXC) are recorded unless NULL.
   Returns 0, or the 1-based index of the first path whose controller or plant returned an
   error. */
int pjnn_run(int64_t paths, int64_t first_path, int64_t steps, uint64_t seed,
             const double* x0, const double* xc0, const double* p_in, const double* scale,
             const double* dW_in, const double* alpha, int64_t delay, double jitter,
             double t0, double dt, const double* q_bd, int64_t win_lo,
             int64_t win_hi, double fall_angle, int stop_on_fall, double* metrics,
             double* x_rec, double* tau_rec, double* sig_rec, int64_t snap_every,
             double* snap_rec) {
  const casadi_real* arg[SZ_ARG];
  casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW];
  casadi_real w[SZ_W];
  int64_t i;
  const double root_dt = sqrt(dt);
  casadi_real p[NP];
  (void)sig_rec;  /* recorded only with a monitor (NM > 0) */
#if !SENSE
  if (delay != 0) return -1;
#endif
  if (delay < 0 || delay > MAX_DELAY || !(jitter >= 0.0 && jitter < 0.5)) return -1;
  memcpy(p, p_in, sizeof p);
  for (i = 0; i < paths; ++i) {
    casadi_real xc_a[NXC], xc_b[NXC], x_a[NX], x_b[NX], tau[NA], tau_act[NA], dW[NW], t;
#if SENSE
    casadi_real ring[(MAX_DELAY + 1) * NX], seen[NX], e_a[NE > 0 ? NE : 1], e_b[NE > 0 ? NE : 1];
#if NE > 0
    casadi_real estimate[NX];
#endif
    casadi_real *e = e_a, *e_next = e_b;
#endif
    casadi_real *xc = xc_a, *xc_next = xc_b, *x = x_a, *x_next = x_b, *swap;
    double z[NW], sum2 = 0.0, peak_effort = 0.0, peak_qb, fell_at = NAN, *row = metrics + i * NMET;
    int64_t k, inside = 0, run = 0, snap = 0;
    int j, fell = 0;
    memcpy(xc, xc0, sizeof(xc_a));
    memcpy(x, x0 + i * NX, sizeof(x_a));
    peak_qb = fabs(x[NQ - 1]);
    for (j = 0; j < NQ; ++j) row[6 + j] = row[6 + NQ + j] = x[j];
    for (j = 0; j < NA; ++j) row[6 + 2 * NQ + j] = tau_act[j] = 0.0;
#if SENSE
    memset(e_a, 0, sizeof(e_a));
#endif
    if (x_rec) memcpy(x_rec + i * (steps + 1) * NX, x, sizeof(x_a));
    if (snap_rec) memcpy(snap_rec + i * (1 + steps / snap_every) * NXC, xc, sizeof(xc_a));
    if (!isfinite(x[NQ - 1]) || fabs(x[NQ - 1]) >= fall_angle) { fell = 1; fell_at = t0; }
    if (win_lo == 0) { sum2 += (x[NQ - 1] - q_bd[0]) * (x[NQ - 1] - q_bd[0]); ++inside; }
    for (k = 0; k < steps && !(fell && stop_on_fall); ++k) {
      double q_b;
      t = t0 + dt * (double)k;
#if NM > 0
      if (sig_rec) {
        arg[0] = xc; arg[1] = x; arg[2] = &t; res[0] = sig_rec + (i * steps + k) * NM;
        if (@MONITOR@(arg, res, iw, w, 0)) return (int)(i + 1);
      }
#endif
#if SENSE
      {
        casadi_real* slot = ring + (k % (delay + 1)) * NX;
        int64_t m;
        for (j = 0; j < NQ; ++j)
          slot[j] = RESOLUTION[j] > 0 ? RESOLUTION[j] * round(x[j] / RESOLUTION[j]) : x[j];
        for (j = NQ; j < NX; ++j) slot[j] = x[j];
        if (k == 0)
          for (m = 1; m <= delay; ++m) memcpy(ring + m * NX, slot, NX * sizeof(casadi_real));
        memcpy(seen, ring + ((k + 1) % (delay + 1)) * NX, sizeof(seen));
      }
#if NE > 0
      arg[0] = e; arg[1] = seen; res[0] = e_next; res[1] = estimate;
      if (@ESTIMATOR@(arg, res, iw, w, 0)) return (int)(i + 1);
      swap = e; e = e_next; e_next = swap;
      arg[0] = xc; arg[1] = estimate;
#else
      arg[0] = xc; arg[1] = seen;
#endif
#else
      arg[0] = xc; arg[1] = x;
#endif
      arg[2] = &t; res[0] = xc_next; res[1] = tau;
      if (@CTRL@(arg, res, iw, w, 0)) return (int)(i + 1);
      for (j = 0; j < NA; ++j) {
        if (fabs(tau[j]) > peak_effort) peak_effort = fabs(tau[j]);
        if (fabs(tau[j]) > row[6 + 2 * NQ + j]) row[6 + 2 * NQ + j] = fabs(tau[j]);
      }
      if (tau_rec) memcpy(tau_rec + (i * steps + k) * NA, tau, sizeof(tau));
      for (j = 0; j < NA; ++j)  /* alpha 1 (no lag): tau itself, bit for bit */
        tau_act[j] = alpha[j] == 1.0 ? tau[j] : tau_act[j] + alpha[j] * (tau[j] - tau_act[j]);
      {
        double root_h = root_dt;
        if (jitter > 0.0) {
          uint64_t counter[4], key[2], r[4];
          counter[0] = (uint64_t)k; counter[1] = (uint64_t)(first_path + i);
          counter[2] = JITTER_BLOCK; counter[3] = 0;
          key[0] = seed; key[1] = STREAM;
          pjnn_philox(counter, key, r);
          p[NP - 1] = 1.0 + jitter * (2.0 * ((double)(r[0] >> 11) / 9007199254740992.0) - 1.0);
          root_h = sqrt(dt * p[NP - 1]);
        }
        if (dW_in) {
          for (j = 0; j < NW; ++j) dW[j] = dW_in[(i * steps + k) * NW + j] * scale[j];
        } else {
          pjnn_normals(seed, (uint64_t)(first_path + i), (uint64_t)k, NW, z);
          for (j = 0; j < NW; ++j) dW[j] = root_h * z[j] * scale[j];
        }
      }
      arg[0] = x; arg[1] = tau_act; arg[2] = dW; arg[3] = p; res[0] = x_next;
      if (@PLANT@(arg, res, iw, w, 0)) return (int)(i + 1);
      swap = xc; xc = xc_next; xc_next = swap;
      swap = x; x = x_next; x_next = swap;
      ++run;
      q_b = x[NQ - 1];
      if (k + 1 >= win_lo && k + 1 <= win_hi) { sum2 += (q_b - q_bd[k + 1]) * (q_b - q_bd[k + 1]); ++inside; }
      if (fabs(q_b) > peak_qb) peak_qb = fabs(q_b);
      for (j = 0; j < NQ; ++j) {
        if (x[j] < row[6 + j]) row[6 + j] = x[j];
        if (x[j] > row[6 + NQ + j]) row[6 + NQ + j] = x[j];
      }
      if (!fell && (!isfinite(q_b) || fabs(q_b) >= fall_angle)) {
        fell = 1;
        fell_at = t0 + dt * (double)(k + 1);
      }
      if (x_rec) memcpy(x_rec + (i * (steps + 1) + k + 1) * NX, x, sizeof(x_a));
      if (snap_rec && (k + 1) % snap_every == 0) {
        ++snap;
        memcpy(snap_rec + (i * (1 + steps / snap_every) + snap) * NXC, xc, sizeof(xc_a));
      }
    }
    row[0] = fell;
    row[1] = fell_at;
    row[2] = (fell || inside == 0) ? NAN : sqrt(sum2 / (double)inside);
    row[3] = peak_effort;
    row[4] = peak_qb;
    row[5] = (double)run;
  }
  return 0;
}
