/* The controller library; see twr_controller.h. Every order, width and default is the
 * generated layout's (twr_layout.h); in a float build everything stays float. */
#include "twr_controller.h"

#include <limits.h>
#include <math.h>
#include <string.h>

#include "twr_calls.h"
#include "twr_defaults.h"

static const twr_lumped_pair PITCH_LAWS[TWR_N_CONTROLLERS] = TWR_PITCH_LAW_TABLE;
static const twr_lumped_pair YAW_LAWS[TWR_N_CONTROLLERS] = TWR_YAW_LAW_TABLE;
static const twr_estimator_pair ESTIMATORS[TWR_N_ESTIMATORS - 1] = TWR_ESTIMATOR_TABLE;

/* Not NaN and not infinite (either makes v - v a NaN); a macro, so that a size-optimised
 * build does not call it. */
#define FINITE(v) ((v) - (v) == 0)
/* a within 1e-6 of b > 0, relative (a timer's period and a supply are set, not measured) */
#define CLOSE(a, b) (TWR_MATH(fabs)((a) - (b)) <= (casadi_real)1e-6 * (b))
#if defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__
#error "twr_controller.c needs NaN and infinity: build it without -ffast-math / -ffinite-math-only"
#endif

int twr_controller_init(twr_controller *c, const twr_controller_config *config) {
  const twr_estimator_pair *pair = NULL;
  long n_e = 0;
  int i;
  if (c) c->configured = c->started = 0; /* a refused configuration will not run */
  if (!c || !config || config->controller < 0 || config->controller >= TWR_N_CONTROLLERS ||
      config->estimator < 0 || config->estimator >= TWR_N_ESTIMATORS || !config->p ||
      !config->pitch_gains || !config->yaw_gains || !FINITE(config->sample_period) ||
      !FINITE(config->v_max) || !(config->deadband >= 0 && config->deadband < 1))
    return TWR_BAD_CONFIG;
  if (!CLOSE(config->sample_period, TWR_SAMPLE_PERIOD)) return TWR_BAD_PERIOD;
  if (!CLOSE(config->v_max, TWR_V_MAX)) return TWR_BAD_SUPPLY;
  if (config->encoder_counts != TWR_ENCODER_COUNTS) return TWR_BAD_ENCODERS;
  if (config->estimator != TWR_ESTIMATOR_NONE) {
    pair = &ESTIMATORS[config->estimator - 1];
    if (!pair->step || !config->estimator_constants) return TWR_BAD_CONFIG; /* not linked */
    n_e = (long)pair->step_sparsity_in(TWR_ARG_STEP_E)[0];
    if ((long)pair->step_sparsity_in(TWR_ARG_STEP_Z)[0] > TWR_MAX_ESTIMATOR_STATE)
      return TWR_BAD_CONFIG;
    if (!CLOSE(config->estimator_constants[TWR_E_SAMPLE_PERIOD], config->sample_period))
      return TWR_BAD_PERIOD; /* constants designed for another period */
  }
  for (i = 0; i < TWR_N_PARAMETERS; ++i)
    if (!FINITE(config->p[i])) return TWR_BAD_CONFIG;
  for (i = 0; i < TWR_N_PITCH_GAINS; ++i)
    if (!FINITE(config->pitch_gains[i])) return TWR_BAD_CONFIG;
  for (i = 0; i < TWR_N_YAW_GAINS; ++i)
    if (!FINITE(config->yaw_gains[i])) return TWR_BAD_CONFIG;
  for (i = 0; i < n_e; ++i)
    if (!FINITE(config->estimator_constants[i])) return TWR_BAD_CONFIG;
  memset(c, 0, sizeof *c);
  c->controller = config->controller;
  c->estimator = config->estimator;
  memcpy(c->p, config->p, sizeof c->p);
  c->e = config->estimator_constants; /* read where they are: no copy in RAM */
  c->quantum = TWR_TWO_PI / (casadi_real)config->encoder_counts;
  c->v_max = config->v_max;
  c->deadband = config->deadband;
  if (twr_call_lumped(&PITCH_LAWS[c->controller], config->pitch_gains, c->k_pitch) ||
      twr_call_lumped(&YAW_LAWS[c->controller], config->yaw_gains, c->k_yaw))
    return TWR_FAILED;
  c->configured = 1;
  return TWR_OK;
}

/* Counts since `base`, in whole counts: modular, so a counter that wraps as a long does
 * still gives the right difference (unsigned arithmetic has no overflow). */
static long since(long count, long base) {
  unsigned long d = (unsigned long)count - (unsigned long)base;
  return d <= (unsigned long)LONG_MAX ? (long)d : -(long)(~d) - 1;
}

/* The whole turn of `count` nearest to it (a multiple of the counts a turn): what the
 * wheel angles are measured from after a start. */
static long nearest_turn(long count, long per_turn) {
  long r = count % per_turn;
  if (r < 0) r += per_turn;
  if (r > per_turn / 2) r -= per_turn;
  return (long)((unsigned long)count - (unsigned long)r);
}

/* y in the layout's order from the readings; 0 if a reading is not one. */
static int readings(const twr_controller *c, casadi_real gyro_y, casadi_real acc_x,
                    casadi_real acc_z, long enc_l, long enc_r, casadi_real *y) {
  if (!FINITE(gyro_y) || !FINITE(acc_x) || !FINITE(acc_z) ||
      TWR_MATH(fabs)(gyro_y) > TWR_GYRO_FULL_SCALE || TWR_MATH(fabs)(acc_x) > TWR_ACCEL_FULL_SCALE ||
      TWR_MATH(fabs)(acc_z) > TWR_ACCEL_FULL_SCALE)
    return 0;
  y[TWR_Y_GYRO_Y] = gyro_y;
  y[TWR_Y_ACC_X] = acc_x;
  y[TWR_Y_ACC_Z] = acc_z;
  y[TWR_Y_ENC_L] = (casadi_real)since(enc_l, c->base_l) * c->quantum;
  y[TWR_Y_ENC_R] = (casadi_real)since(enc_r, c->base_r) * c->quantum;
  return 1;
}

int twr_controller_start(twr_controller *c, const casadi_real *imu, long enc_l, long enc_r) {
  casadi_real y[TWR_N_MEASUREMENTS];
  c->started = 0;
  if (!c->configured || c->estimator == TWR_ESTIMATOR_NONE) return TWR_BAD_CONFIG;
  c->base_l = nearest_turn(enc_l, TWR_ENCODER_COUNTS);
  c->base_r = nearest_turn(enc_r, TWR_ENCODER_COUNTS);
  if (!readings(c, imu[TWR_IMU_GYRO_Y], imu[TWR_IMU_ACC_X], imu[TWR_IMU_ACC_Z], enc_l, enc_r, y))
    return TWR_BAD_MEASUREMENT;
  if (twr_call_init(&ESTIMATORS[c->estimator - 1], y, c->p, c->e, c->z)) return TWR_FAILED;
  c->last_l = enc_l;
  c->last_r = enc_r;
  memset(c->v_before, 0, sizeof c->v_before);
  c->started = 1;
  return TWR_OK;
}

/* Motors off, and the estimator restarts: a fault or a fall ends the run. */
static int off(twr_controller *c, casadi_real *v, int status) {
  int i;
  for (i = 0; i < TWR_N_INPUTS; ++i) v[i] = 0;
  c->started = 0;
  return status;
}

int twr_controller_act(twr_controller *c, const casadi_real *x, const casadi_real *yd,
                       const casadi_real *phid, casadi_real *v) {
  casadi_real u[TWR_N_LAW_OUTPUTS] = {0};
  int clipped = 0;
  if (!c->configured) return off(c, v, TWR_BAD_CONFIG);
  if (!FINITE(x[TWR_X_PSI])) return off(c, v, TWR_FAILED);
  if (!(TWR_MATH(fabs)(x[TWR_X_PSI]) <= TWR_FALL_ANGLE)) return off(c, v, TWR_FALLEN);
  if (twr_call_laws(&PITCH_LAWS[c->controller], c->k_pitch, &YAW_LAWS[c->controller], c->k_yaw,
                    x, yd, phid, c->v_max, u, v, &clipped) ||
      !FINITE(u[TWR_U1]) || !FINITE(u[TWR_U2]))
    return off(c, v, TWR_FAILED);
  memcpy(c->v_before, v, sizeof c->v_before); /* what the motors get, the deadband lost */
  if (c->deadband > 0) {
    casadi_real shift = c->deadband * c->v_max;
    int i;
    for (i = 0; i < TWR_N_INPUTS; ++i) {
      if (v[i] > 0) v[i] = v[i] + shift < c->v_max ? v[i] + shift : c->v_max;
      if (v[i] < 0) v[i] = v[i] - shift > -c->v_max ? v[i] - shift : -c->v_max;
    }
  }
  return clipped ? TWR_SATURATED : TWR_OK;
}

int twr_controller_step(twr_controller *c, const twr_measurement *m, const casadi_real *yd,
                        const casadi_real *phid, casadi_real *v) {
  casadi_real y[TWR_N_MEASUREMENTS];
  if (!c->configured) return off(c, v, TWR_BAD_CONFIG);
  if (!c->started) return off(c, v, TWR_NOT_STARTED);
  if (!readings(c, m->gyro_y, m->acc_x, m->acc_z, m->enc_l, m->enc_r, y))
    return off(c, v, TWR_BAD_MEASUREMENT);
  if (twr_call_step(&ESTIMATORS[c->estimator - 1], c->z, y, c->v_before, c->p, c->e, c->x_hat))
    return off(c, v, TWR_FAILED);
  c->last_l = m->enc_l;
  c->last_r = m->enc_r;
  return twr_controller_act(c, c->x_hat, yd, phid, v);
}

const casadi_real *twr_controller_estimate(const twr_controller *c) { return c->x_hat; }

long twr_controller_rebase(twr_controller *c) {
  const long per_turn = TWR_ENCODER_COUNTS; /* the configuration's (init checks it) */
  const twr_estimator_pair *pair;
  casadi_real z0[TWR_MAX_ESTIMATOR_STATE] = {0}, z1[TWR_MAX_ESTIMATOR_STATE] = {0};
  casadi_real y0[TWR_N_MEASUREMENTS] = {0}, y1[TWR_N_MEASUREMENTS] = {0};
  long mean, k, r;
  unsigned long shift;
  int i;
  if (!c || !c->configured || !c->started) return 0;
  /* in whole counts, halves first: no overflow */
  mean = since(c->last_l, c->base_l) / 2 + since(c->last_r, c->base_r) / 2;
  k = mean / per_turn;
  if (k < TWR_REBASE_TURNS && k > -TWR_REBASE_TURNS) return 0;
  r = mean % per_turn;
  if (r > per_turn / 2) ++k;
  if (r < -(per_turn / 2)) --k;
  shift = (unsigned long)k * (unsigned long)per_turn;
  /* The initialisations at the last counts from the old and the new origin, upright: an
   * initialisation is affine in the encoders, with coefficients the IMU does not change,
   * so their difference is how the state moves with the origin. */
  y0[TWR_Y_ACC_Z] = y1[TWR_Y_ACC_Z] = c->p[TWR_P_g];
  y0[TWR_Y_ENC_L] = (casadi_real)since(c->last_l, c->base_l) * c->quantum;
  y0[TWR_Y_ENC_R] = (casadi_real)since(c->last_r, c->base_r) * c->quantum;
  y1[TWR_Y_ENC_L] = (casadi_real)since(c->last_l, (long)((unsigned long)c->base_l + shift)) *
                    c->quantum;
  y1[TWR_Y_ENC_R] = (casadi_real)since(c->last_r, (long)((unsigned long)c->base_r + shift)) *
                    c->quantum;
  pair = &ESTIMATORS[c->estimator - 1];
  if (twr_call_init(pair, y0, c->p, c->e, z0) || twr_call_init(pair, y1, c->p, c->e, z1))
    return 0; /* nothing moved */
  for (i = 0; i < TWR_MAX_ESTIMATOR_STATE; ++i) c->z[i] += z1[i] - z0[i];
  c->base_l = (long)((unsigned long)c->base_l + shift);
  c->base_r = (long)((unsigned long)c->base_r + shift);
  return k;
}

int twr_drive_init(twr_drive *d, const casadi_real *settings) {
  int i;
  if (!d || !settings) return TWR_BAD_CONFIG;
  for (i = 0; i < TWR_N_DRIVE_SETTINGS; ++i)
    if (!FINITE(settings[i]) || (i != TWR_DRIVE_FLAT_PER_METRE && !(settings[i] > 0)))
      return TWR_BAD_CONFIG;
  memset(d->s, 0, sizeof d->s);
  memcpy(d->settings, settings, sizeof d->settings);
  return TWR_OK;
}

int twr_drive_step(twr_drive *d, casadi_real speed, casadi_real yaw_rate, casadi_real *yd,
                   casadi_real *phid) {
  casadi_real command[TWR_N_DRIVE_COMMAND];
  if (!FINITE(speed) || !FINITE(yaw_rate)) return TWR_BAD_MEASUREMENT;
  command[TWR_DRIVE_SPEED] = speed;
  command[TWR_DRIVE_YAW_RATE] = yaw_rate;
  return twr_call_drive(d->s, command, d->settings, yd, phid) ? TWR_FAILED : TWR_OK;
}

long twr_drive_rebase(twr_drive *d, twr_controller *c) {
  long k = twr_controller_rebase(c);
  /* y = c_theta theta + ...: a turn moves it by 2 pi c_theta = 2 pi R flat_per_metre */
  if (k)
    d->s[TWR_DRIVE_STATE_Y_D] -=
        (casadi_real)k * TWR_TWO_PI * c->p[TWR_P_R] * d->settings[TWR_DRIVE_FLAT_PER_METRE];
  return k;
}
