/* The plain-C closed loop; see twr_loop.h. */
#include "twr_loop.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*twr_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                            casadi_real *w, int mem);

enum { R_INDEX = 2, W_INDEX = 5, MAX_LUMPED = 64 };

static const casadi_real FALL_ANGLE = 1.5707963267948966;

/* A generated pair: k = of_inputs(p or gains), once per run; then apply(..., k). */
typedef struct {
  twr_function of_inputs, apply;
  const casadi_int *(*k_sparsity)(casadi_int);
} lumped_pair;

#define PAIR(of_inputs, apply) {of_inputs, apply, of_inputs##_sparsity_out}
/* Indexed by TWR_PLANT_*. */
static const lumped_pair PLANTS[] = {
    PAIR(twr_lumped_parameters_linear, twr_plant_linear_lumped),
    PAIR(twr_lumped_parameters_paper, twr_plant_paper_lumped),
    PAIR(twr_lumped_parameters_exact, twr_plant_exact_lumped)};
/* [TWR_LQR, TWR_BACKSTEPPING][pitch, yaw]. */
static const lumped_pair LAWS[][2] = {
    {PAIR(twr_lumped_gains_state_feedback_pitch, twr_state_feedback_pitch_lumped),
     PAIR(twr_lumped_gains_state_feedback_yaw, twr_state_feedback_yaw_lumped)},
    {PAIR(twr_lumped_gains_backstepping_pitch, twr_backstepping_pitch_lumped),
     PAIR(twr_lumped_gains_backstepping_yaw, twr_backstepping_yaw_lumped)}};
#undef PAIR

/* A pair with the k of this run. */
typedef struct {
  const lumped_pair *pair;
  casadi_real k[MAX_LUMPED];
} lumped;

/* Evaluates f(in) -> out for a one-input, one-output generated function. */
static void call1(twr_function f, const casadi_real *in, casadi_real *out) {
  const casadi_real *arg[1];
  casadi_real *res[1];
  arg[0] = in;
  res[0] = out;
  f(arg, res, NULL, NULL, 0);
}

/* k of `pair` from `in`; 0 if k does not fit. */
static int prepare(const lumped_pair *pair, const casadi_real *in, lumped *out) {
  if (pair->k_sparsity(0)[0] > MAX_LUMPED) return 0;
  out->pair = pair;
  call1(pair->of_inputs, in, out->k);
  return 1;
}

typedef struct {
  lumped plant;
  casadi_real R;
} plant_model;

/* d/dt [x, X, Y] with v held. */
static void rate(const plant_model *model, const casadi_real *s, const casadi_real *v,
                 casadi_real *ds) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  /* Read before the plant writes ds (which might alias s), so that sin and cos of
   * the one heading can be computed together. */
  casadi_real speed = model->R * s[2], heading = s[4];
  arg[0] = s;
  arg[1] = v;
  arg[2] = model->plant.k;
  res[0] = ds;
  model->plant.pair->apply(arg, res, NULL, NULL, 0);
  ds[6] = speed * cos(heading);
  ds[7] = speed * sin(heading);
}

static void rk4_step(const plant_model *model, casadi_real dt, const casadi_real *v,
                     casadi_real *s) {
  casadi_real k1[TWR_LOOP_STATE], k2[TWR_LOOP_STATE], k3[TWR_LOOP_STATE], k4[TWR_LOOP_STATE];
  casadi_real tmp[TWR_LOOP_STATE];
  casadi_real half = dt / 2, sixth = dt / 6;
  int i;
  rate(model, s, v, k1);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + half * k1[i];
  rate(model, tmp, v, k2);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + half * k2[i];
  rate(model, tmp, v, k3);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + dt * k3[i];
  rate(model, tmp, v, k4);
  for (i = 0; i < TWR_LOOP_STATE; ++i)
    s[i] = s[i] + sixth * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

static void measure(const twr_loop_settings *st, const casadi_real *x, casadi_real noise,
                    casadi_real *y) {
  memcpy(y, x, 6 * sizeof(casadi_real));
  if (st->encoder_counts > 0) {
    casadi_real q = 2 * 3.141592653589793 / (casadi_real)st->encoder_counts;
    casadi_real half_track = st->p[W_INDEX] / (2 * st->p[R_INDEX]);
    casadi_real left = floor((y[0] - half_track * y[4]) / q + 0.5) * q;
    casadi_real right = floor((y[0] + half_track * y[4]) / q + 0.5) * q;
    y[0] = (left + right) / 2;
    y[4] = (right - left) / (2 * half_track);
  }
  y[3] += noise;
}

static casadi_real clip(casadi_real v, casadi_real limit) {
  return v > limit ? limit : (v < -limit ? -limit : v);
}

static casadi_real evaluate_law(const lumped *law, const casadi_real *x, const casadi_real *r) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  casadi_real u;
  arg[0] = x;
  arg[1] = r;
  arg[2] = law->k;
  res[0] = &u;
  law->pair->apply(arg, res, NULL, NULL, 0);
  return u;
}

static void control(const twr_loop_settings *st, const lumped *pitch, const lumped *yaw,
                    const casadi_real *y, const casadi_real *yd, const casadi_real *phid,
                    casadi_real *v) {
  casadi_real u1 = evaluate_law(pitch, y, yd), u2 = evaluate_law(yaw, y + 4, phid);
  v[0] = clip((u1 - u2) / 2, st->v_max);
  v[1] = clip((u1 + u2) / 2, st->v_max);
}

/* The loop; state k is states[k * state_stride], the voltages of sample k
 * voltages[k * voltage_stride] (stride 0: one row, overwritten, for batch runs). */
static long loop(const twr_loop_settings *st, long n, const casadi_real *x0,
                 const casadi_real *yd, const casadi_real *phid,
                 const casadi_real *gyro_noise, casadi_real *states, long state_stride,
                 casadi_real *voltages, long voltage_stride, int *fell) {
  casadi_real measured[TWR_MAX_DELAY][6];
  plant_model model;
  lumped pitch, yaw;
  casadi_real dt;
  long k;
  int i;
  *fell = 0;
  if (st->plant < 0 || st->plant > TWR_PLANT_EXACT || st->controller < 0 ||
      st->controller > TWR_BACKSTEPPING || st->substeps < 1 || st->delay < 0 ||
      st->delay >= TWR_MAX_DELAY || !prepare(&PLANTS[st->plant], st->p, &model.plant) ||
      !prepare(&LAWS[st->controller][0], st->pitch_gains, &pitch) ||
      !prepare(&LAWS[st->controller][1], st->yaw_gains, &yaw))
    return -1;
  model.R = st->p[R_INDEX];
  dt = st->sample_period / st->substeps;
  memcpy(states, x0, 6 * sizeof(casadi_real));
  states[6] = 0;
  states[7] = 0;
  if (!(fabs(states[1]) <= FALL_ANGLE)) { /* already past the fall angle: a fall at t = 0 */
    *fell = 1;
    return 0;
  }
  for (k = 0; k < n; ++k) {
    casadi_real *now = states + k * state_stride, *s = now + state_stride;
    casadi_real *v = voltages + k * voltage_stride;
    long seen = k - st->delay < 0 ? 0 : k - st->delay;
    measure(st, now, gyro_noise ? gyro_noise[k] : 0, measured[k % TWR_MAX_DELAY]);
    control(st, &pitch, &yaw, measured[seen % TWR_MAX_DELAY], yd + 5 * k, phid + 3 * k, v);
    if (s != now) memcpy(s, now, TWR_LOOP_STATE * sizeof(casadi_real));
    for (i = 0; i < st->substeps; ++i) rk4_step(&model, dt, v, s);
    if (!(fabs(s[1]) <= FALL_ANGLE)) {
      *fell = 1;
      return k + 1;
    }
  }
  return n;
}

long twr_loop_run(const twr_loop_settings *st, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid,
                  const casadi_real *gyro_noise, casadi_real *states,
                  casadi_real *voltages, int *fell) {
  return loop(st, n, x0, yd, phid, gyro_noise, states, TWR_LOOP_STATE, voltages, 2, fell);
}

int twr_loop_batch(const twr_loop_settings *st, long runs, long n, const casadi_real *x0,
                   const casadi_real *p, const casadi_real *yd, const casadi_real *phid,
                   const casadi_real *gyro_noise, casadi_real *final_states, long *done,
                   int *fell) {
  twr_loop_settings one = *st;
  casadi_real v[2];
  long r;
  for (r = 0; r < runs; ++r) {
    one.p = p + 18 * r;
    done[r] = loop(&one, n, x0 + 6 * r, yd, phid, gyro_noise ? gyro_noise + n * r : NULL,
                   final_states + TWR_LOOP_STATE * r, 0, v, 0, fell + r);
    if (done[r] < 0) return -1;
  }
  return 0;
}
