/* The plain-C closed loop; see twr_loop.h. Every order, width and default is the
 * generated layout's (twr_layout.h). Built with -Dcasadi_real=float it stays in single
 * precision: the math through TWR_MATH (sinf, ...), every constant a casadi_real. */
#include "twr_loop.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "twr_tables.h"

static const twr_lumped_pair PLANTS[TWR_N_PLANTS] = TWR_PLANT_TABLE;
static const twr_lumped_pair PITCH_LAWS[TWR_N_CONTROLLERS] = TWR_PITCH_LAW_TABLE;
static const twr_lumped_pair YAW_LAWS[TWR_N_CONTROLLERS] = TWR_YAW_LAW_TABLE;
static const twr_estimator_pair ESTIMATORS[TWR_N_ESTIMATORS - 1] = TWR_ESTIMATOR_TABLE;

/* A pair with the k of this run. */
typedef struct {
  const twr_lumped_pair *pair;
  casadi_real k[TWR_MAX_LUMPED];
} lumped;

/* k of `pair` from `in` into k; 0 if k does not fit or the generated function fails. */
static int lumped_k(const twr_lumped_pair *pair, const casadi_real *in, casadi_real *k) {
  const casadi_real *arg[1];
  casadi_real *res[1];
  if (pair->k_sparsity(0)[0] > TWR_MAX_LUMPED) return 0;
  arg[0] = in;
  res[0] = k;
  return pair->of_inputs(arg, res, NULL, NULL, 0) == 0;
}

static int prepare(const twr_lumped_pair *pair, const casadi_real *in, lumped *out) {
  out->pair = pair;
  return lumped_k(pair, in, out->k);
}

/* xdot of the plant at x under v (no position rates). */
static int plant_rate(const twr_robot *robot, const casadi_real *x, const casadi_real *v,
                      casadi_real *xdot) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  arg[0] = x;
  arg[1] = v;
  arg[2] = robot->k;
  res[0] = xdot;
  return PLANTS[robot->plant].apply(arg, res, NULL, NULL, 0);
}

/* d/dt [x, X, Y] with v held; nonzero if the generated plant fails. */
static int rate(const twr_robot *robot, const casadi_real *s, const casadi_real *v,
                casadi_real *ds) {
  /* Read before the plant writes ds (which might alias s), so that sin and cos of
   * the one heading can be computed together. */
  casadi_real speed = robot->p[TWR_P_R] * s[TWR_X_THETA_DOT], heading = s[TWR_X_PHI];
  int status = plant_rate(robot, s, v, ds);
  ds[TWR_N_STATE] = speed * TWR_MATH(cos)(heading);
  ds[TWR_N_STATE + 1] = speed * TWR_MATH(sin)(heading);
  return status;
}

static int rk4_step(const twr_robot *robot, casadi_real dt, const casadi_real *v,
                    casadi_real *s) {
  casadi_real k1[TWR_N_LOOP_STATE], k2[TWR_N_LOOP_STATE], k3[TWR_N_LOOP_STATE];
  casadi_real k4[TWR_N_LOOP_STATE], tmp[TWR_N_LOOP_STATE];
  casadi_real half = dt / 2, sixth = dt / 6;
  int i, status = rate(robot, s, v, k1);
  for (i = 0; i < TWR_N_LOOP_STATE; ++i) tmp[i] = s[i] + half * k1[i];
  status |= rate(robot, tmp, v, k2);
  for (i = 0; i < TWR_N_LOOP_STATE; ++i) tmp[i] = s[i] + half * k2[i];
  status |= rate(robot, tmp, v, k3);
  for (i = 0; i < TWR_N_LOOP_STATE; ++i) tmp[i] = s[i] + dt * k3[i];
  status |= rate(robot, tmp, v, k4);
  for (i = 0; i < TWR_N_LOOP_STATE; ++i)
    s[i] = s[i] + sixth * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  return status;
}

int twr_robot_init(twr_robot *robot, const twr_loop_settings *st) {
  if (!robot || !st || !st->p || st->plant < 0 || st->plant >= TWR_N_PLANTS ||
      st->substeps < 1 || st->encoder_counts < 0)
    return TWR_INVALID_SETTINGS;
  robot->plant = st->plant;
  robot->substeps = st->substeps;
  robot->encoder_counts = st->encoder_counts;
  robot->dt = st->sample_period / st->substeps;
  memcpy(robot->p, st->p, sizeof robot->p);
  if (st->mount)
    memcpy(robot->mount, st->mount, sizeof robot->mount);
  else
    memset(robot->mount, 0, sizeof robot->mount);
  return lumped_k(&PLANTS[st->plant], st->p, robot->k) ? 0 : TWR_FUNCTION_FAILED;
}

int twr_robot_advance(const twr_robot *robot, const casadi_real *v, casadi_real *s) {
  int i;
  for (i = 0; i < robot->substeps; ++i)
    if (rk4_step(robot, robot->dt, v, s)) return TWR_FUNCTION_FAILED;
  return 0;
}

/* The nearest multiple of q (an encoder's reading of `angle`, q = one count). */
static casadi_real round_to(casadi_real angle, casadi_real q) {
  return TWR_MATH(floor)(angle / q + (casadi_real)0.5) * q;
}

static void measure(const twr_robot *robot, const casadi_real *x, casadi_real noise,
                    casadi_real *y) {
  memcpy(y, x, TWR_N_STATE * sizeof(casadi_real));
  if (robot->encoder_counts > 0) {
    casadi_real q = TWR_TWO_PI / (casadi_real)robot->encoder_counts;
    casadi_real half_track = robot->p[TWR_P_W] / (2 * robot->p[TWR_P_R]);
    casadi_real left = round_to(y[TWR_X_THETA] - half_track * y[TWR_X_PHI], q);
    casadi_real right = round_to(y[TWR_X_THETA] + half_track * y[TWR_X_PHI], q);
    y[TWR_X_THETA] = (left + right) / 2;
    y[TWR_X_PHI] = (right - left) / (2 * half_track);
  }
  y[TWR_X_PSI_DOT] += noise;
}

int twr_robot_read(const twr_robot *robot, const casadi_real *s, const casadi_real *v,
                   const casadi_real *error, casadi_real *y) {
  static const casadi_real none[3] = {0};
  casadi_real held[TWR_N_STATE], xdot[TWR_N_STATE] = {0};
  const casadi_real *arg[4];
  casadi_real *res[1];
  int status = 0, i;
  if (!error) error = none;
  memcpy(held, s, sizeof held);
  if (v)
    status = plant_rate(robot, s, v, xdot);
  else /* held still: no rates, no accelerations */
    held[TWR_X_THETA_DOT] = held[TWR_X_PSI_DOT] = held[TWR_X_PHI_DOT] = 0;
  arg[0] = held;
  arg[1] = xdot;
  arg[2] = robot->p;
  arg[3] = robot->mount;
  res[0] = y;
  status |= TWR_SENSORS(arg, res, NULL, NULL, 0);
  y[TWR_Y_GYRO_Y] += error[0];
  y[TWR_Y_ACC_X] += error[1];
  y[TWR_Y_ACC_Z] += error[2];
  if (robot->encoder_counts > 0) {
    casadi_real q = TWR_TWO_PI / (casadi_real)robot->encoder_counts;
    for (i = TWR_Y_ENC_L; i <= TWR_Y_ENC_R; ++i) y[i] = round_to(y[i], q);
  }
  return status ? TWR_FUNCTION_FAILED : 0;
}

/* One estimator step: z <- z_next, x_hat; nonzero if the generated function fails. */
static int estimate(const twr_loop_settings *st, const twr_estimator_pair *pair, casadi_real *z,
                    const casadi_real *y, const casadi_real *v, casadi_real *x_hat) {
  casadi_real next[TWR_MAX_ESTIMATOR_STATE];
  const casadi_real *arg[] = {NULL, NULL, NULL, NULL, NULL};
  casadi_real *res[] = {NULL, NULL};
  int status;
  arg[0] = z;
  arg[1] = y;
  arg[2] = v;
  arg[3] = st->estimator_p;
  arg[4] = st->estimator_constants;
  res[0] = next;
  res[1] = x_hat;
  status = pair->step(arg, res, NULL, NULL, 0);
  memcpy(z, next, (size_t)pair->step_sparsity_in(0)[0] * sizeof(casadi_real));
  return status;
}

static casadi_real clip(casadi_real v, casadi_real limit) {
  return v > limit ? limit : (v < -limit ? -limit : v);
}

static int evaluate_law(const lumped *law, const casadi_real *x, const casadi_real *r,
                        casadi_real *u) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  arg[0] = x;
  arg[1] = r;
  arg[2] = law->k;
  res[0] = u;
  return law->pair->apply(arg, res, NULL, NULL, 0);
}

static int control(const twr_loop_settings *st, const lumped *pitch, const lumped *yaw,
                   const casadi_real *y, const casadi_real *yd, const casadi_real *phid,
                   casadi_real *v) {
  casadi_real u1 = 0, u2 = 0;
  int status = evaluate_law(pitch, y, yd, &u1);
  status |= evaluate_law(yaw, y + TWR_N_PITCH_STATE, phid, &u2);
  v[0] = clip((u1 - u2) / 2, st->v_max);
  v[1] = clip((u1 + u2) / 2, st->v_max);
  return status;
}

/* The samples waiting out the delay: true states without an estimator, else readings
 * with the voltage held while each was read. */
typedef union {
  casadi_real measured[TWR_MAX_DELAY][TWR_N_STATE];
  struct {
    casadi_real readings[TWR_MAX_DELAY][TWR_N_MEASUREMENTS];
    casadi_real applied[TWR_MAX_DELAY][TWR_N_INPUTS];
  } read;
} delay_line;

/* The loop; state k is states[k * state_stride], the voltages of sample k
 * voltages[k * voltage_stride] (stride 0: one row, overwritten, for batch runs), the
 * estimation record of sample k estimates[k * TWR_N_ESTIMATE_RECORD] (if not NULL). */
static long loop(const twr_loop_settings *st, long n, const casadi_real *x0,
                 const casadi_real *yd, const casadi_real *phid, const casadi_real *noise,
                 casadi_real *states, long state_stride, casadi_real *voltages,
                 long voltage_stride, casadi_real *estimates, int *fell) {
  static const casadi_real quiet[TWR_N_NOISE] = {0};
  delay_line line;
  casadi_real z[TWR_MAX_ESTIMATOR_STATE], x_hat[TWR_N_ESTIMATE], v_before[TWR_N_INPUTS] = {0};
  casadi_real error[3], gyro_bias = 0;
  const twr_estimator_pair *estimator = NULL;
  twr_robot robot;
  lumped pitch, yaw;
  long k;
  int i, status;
  *fell = 0;
  if (st->controller < 0 || st->controller >= TWR_N_CONTROLLERS || st->delay < 0 ||
      st->delay >= TWR_MAX_DELAY || st->estimator < 0 || st->estimator >= TWR_N_ESTIMATORS)
    return TWR_INVALID_SETTINGS;
  if (st->estimator != TWR_ESTIMATOR_NONE) {
    estimator = &ESTIMATORS[st->estimator - 1];
    if (!estimator->step || !st->estimator_p || !st->estimator_constants || !st->mount ||
        !st->sensor_bias || estimator->step_sparsity_in(0)[0] > TWR_MAX_ESTIMATOR_STATE)
      return TWR_INVALID_SETTINGS;
  }
  if ((status = twr_robot_init(&robot, st)) != 0) return status;
  if (!prepare(&PITCH_LAWS[st->controller], st->pitch_gains, &pitch) ||
      !prepare(&YAW_LAWS[st->controller], st->yaw_gains, &yaw))
    return TWR_FUNCTION_FAILED;
  memcpy(states, x0, TWR_N_STATE * sizeof(casadi_real));
  for (i = TWR_N_STATE; i < TWR_N_LOOP_STATE; ++i) states[i] = 0; /* the axle at X = Y = 0 */
  if (!(TWR_MATH(fabs)(states[TWR_X_PSI]) <= TWR_FALL_ANGLE)) { /* fallen already: at t = 0 */
    *fell = 1;
    return 0;
  }
  if (estimator) { /* from the mean of readings with the robot held still at x0 */
    const casadi_real *n0 = noise ? noise : quiet;
    casadi_real y[TWR_N_MEASUREMENTS];
    const casadi_real *arg[3];
    casadi_real *res[1];
    gyro_bias = st->sensor_bias[0];
    error[0] = gyro_bias + n0[TWR_NOISE_GYRO_Y];
    error[1] = st->sensor_bias[1] + n0[TWR_NOISE_ACC_X];
    error[2] = st->sensor_bias[2] + n0[TWR_NOISE_ACC_Z];
    if (twr_robot_read(&robot, states, NULL, error, y)) return TWR_FUNCTION_FAILED;
    arg[0] = y;
    arg[1] = st->estimator_p;
    arg[2] = st->estimator_constants;
    res[0] = z;
    if (estimator->init(arg, res, NULL, NULL, 0)) return TWR_FUNCTION_FAILED;
  }
  for (k = 0; k < n; ++k) {
    casadi_real *now = states + k * state_stride, *s = now + state_stride;
    casadi_real *v = voltages + k * voltage_stride;
    const casadi_real *nk = noise ? noise + TWR_N_NOISE * (k + 1) : quiet;
    long seen = k - st->delay < 0 ? 0 : k - st->delay;
    if (estimator) {
      error[0] = gyro_bias + nk[TWR_NOISE_GYRO_Y];
      error[1] = st->sensor_bias[1] + nk[TWR_NOISE_ACC_X];
      error[2] = st->sensor_bias[2] + nk[TWR_NOISE_ACC_Z];
      memcpy(line.read.applied[k % TWR_MAX_DELAY], v_before, sizeof v_before);
      if (twr_robot_read(&robot, now, v_before, error, line.read.readings[k % TWR_MAX_DELAY]) ||
          estimate(st, estimator, z, line.read.readings[seen % TWR_MAX_DELAY],
                   line.read.applied[seen % TWR_MAX_DELAY], x_hat))
        return TWR_FUNCTION_FAILED;
      if (estimates) {
        casadi_real *record = estimates + TWR_N_ESTIMATE_RECORD * k;
        memcpy(record, x_hat, TWR_N_ESTIMATE * sizeof(casadi_real));
        record[TWR_N_ESTIMATE] = gyro_bias;
      }
      gyro_bias += nk[TWR_NOISE_GYRO_BIAS_WALK];
      status = control(st, &pitch, &yaw, x_hat, yd + TWR_N_PITCH_REFERENCE * k,
                       phid + TWR_N_YAW_REFERENCE * k, v);
      memcpy(v_before, v, sizeof v_before);
    } else {
      measure(&robot, now, nk[TWR_NOISE_GYRO_Y], line.measured[k % TWR_MAX_DELAY]);
      status = control(st, &pitch, &yaw, line.measured[seen % TWR_MAX_DELAY],
                       yd + TWR_N_PITCH_REFERENCE * k, phid + TWR_N_YAW_REFERENCE * k, v);
    }
    if (status) return TWR_FUNCTION_FAILED;
    if (s != now) memcpy(s, now, TWR_N_LOOP_STATE * sizeof(casadi_real));
    if (twr_robot_advance(&robot, v, s)) return TWR_FUNCTION_FAILED;
    if (!(TWR_MATH(fabs)(s[TWR_X_PSI]) <= TWR_FALL_ANGLE)) {
      *fell = 1;
      return k + 1;
    }
  }
  return n;
}

long twr_loop_run(const twr_loop_settings *st, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid, const casadi_real *noise,
                  casadi_real *states, casadi_real *voltages, casadi_real *estimates,
                  int *fell) {
  return loop(st, n, x0, yd, phid, noise, states, TWR_N_LOOP_STATE, voltages, TWR_N_INPUTS,
              estimates, fell);
}

int twr_loop_batch(const twr_loop_settings *st, long runs, long n, const casadi_real *x0,
                   const casadi_real *p, const casadi_real *yd, const casadi_real *phid,
                   const casadi_real *noise, casadi_real *final_states, long *done,
                   int *fell) {
  twr_loop_settings one = *st;
  casadi_real v[TWR_N_INPUTS];
  long r;
  for (r = 0; r < runs; ++r) {
    one.p = p + TWR_N_PARAMETERS * r;
    done[r] = loop(&one, n, x0 + TWR_N_STATE * r, yd, phid,
                   noise ? noise + TWR_N_NOISE * (n + 1) * r : NULL,
                   final_states + TWR_N_LOOP_STATE * r, 0, v, 0, NULL, fell + r);
    if (done[r] < 0) return (int)done[r];
  }
  return 0;
}
