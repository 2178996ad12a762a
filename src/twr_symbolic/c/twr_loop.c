/* The plain-C closed loop; see twr_loop.h. */
#include "twr_loop.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

typedef int (*twr_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                            casadi_real *w, int mem);

enum { R_INDEX = 2, W_INDEX = 5 };

static const casadi_real FALL_ANGLE = 1.5707963267948966;

static twr_function plant_function(int plant) {
  switch (plant) {
    case TWR_PLANT_LINEAR: return twr_plant_linear;
    case TWR_PLANT_PAPER: return twr_plant_paper;
    case TWR_PLANT_EXACT: return twr_plant_exact;
    default: return NULL;
  }
}

/* d/dt [x, X, Y] with v held. */
static void rate(twr_function plant, const casadi_real *s, const casadi_real *v,
                 const casadi_real *p, casadi_real *ds) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  casadi_real speed = p[R_INDEX] * s[2];
  arg[0] = s;
  arg[1] = v;
  arg[2] = p;
  res[0] = ds;
  plant(arg, res, NULL, NULL, 0);
  ds[6] = speed * cos(s[4]);
  ds[7] = speed * sin(s[4]);
}

static void rk4_step(twr_function plant, casadi_real dt, const casadi_real *v,
                     const casadi_real *p, casadi_real *s) {
  casadi_real k1[TWR_LOOP_STATE], k2[TWR_LOOP_STATE], k3[TWR_LOOP_STATE], k4[TWR_LOOP_STATE];
  casadi_real tmp[TWR_LOOP_STATE];
  casadi_real half = dt / 2, sixth = dt / 6;
  int i;
  rate(plant, s, v, p, k1);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + half * k1[i];
  rate(plant, tmp, v, p, k2);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + half * k2[i];
  rate(plant, tmp, v, p, k3);
  for (i = 0; i < TWR_LOOP_STATE; ++i) tmp[i] = s[i] + dt * k3[i];
  rate(plant, tmp, v, p, k4);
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

static void control(const twr_loop_settings *st, const casadi_real *y, const casadi_real *yd,
                    const casadi_real *phid, casadi_real *v) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  casadi_real u1, u2;
  arg[0] = y;
  arg[1] = yd;
  arg[2] = st->pitch_gains;
  res[0] = &u1;
  if (st->controller == TWR_LQR) twr_state_feedback_pitch(arg, res, NULL, NULL, 0);
  else twr_backstepping_pitch(arg, res, NULL, NULL, 0);
  arg[0] = y + 4;
  arg[1] = phid;
  arg[2] = st->yaw_gains;
  res[0] = &u2;
  if (st->controller == TWR_LQR) twr_state_feedback_yaw(arg, res, NULL, NULL, 0);
  else twr_backstepping_yaw(arg, res, NULL, NULL, 0);
  v[0] = clip((u1 - u2) / 2, st->v_max);
  v[1] = clip((u1 + u2) / 2, st->v_max);
}

long twr_loop_run(const twr_loop_settings *st, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid,
                  const casadi_real *gyro_noise, casadi_real *states,
                  casadi_real *voltages, int *fell) {
  casadi_real measured[TWR_MAX_DELAY][6];
  twr_function plant = plant_function(st->plant);
  casadi_real dt;
  long k;
  int i;
  *fell = 0;
  if (plant == NULL || st->substeps < 1 || st->delay < 0 || st->delay >= TWR_MAX_DELAY ||
      (st->controller != TWR_LQR && st->controller != TWR_BACKSTEPPING))
    return -1;
  dt = st->sample_period / st->substeps;
  memcpy(states, x0, 6 * sizeof(casadi_real));
  states[6] = 0;
  states[7] = 0;
  for (k = 0; k < n; ++k) {
    casadi_real *s = states + (k + 1) * TWR_LOOP_STATE;
    long seen = k - st->delay < 0 ? 0 : k - st->delay;
    measure(st, states + k * TWR_LOOP_STATE, gyro_noise ? gyro_noise[k] : 0,
            measured[k % TWR_MAX_DELAY]);
    control(st, measured[seen % TWR_MAX_DELAY], yd + 5 * k, phid + 3 * k, voltages + 2 * k);
    memcpy(s, states + k * TWR_LOOP_STATE, TWR_LOOP_STATE * sizeof(casadi_real));
    for (i = 0; i < st->substeps; ++i) rk4_step(plant, dt, voltages + 2 * k, st->p, s);
    if (!(fabs(s[1]) <= FALL_ANGLE)) {
      *fell = 1;
      return k + 1;
    }
  }
  return n;
}
