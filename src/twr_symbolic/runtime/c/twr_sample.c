/* One sample of the closed loop; see twr_sample.h. Every order, width and default is the
 * generated layout's (twr_layout.h). Built with -Dcasadi_real=float it stays in single
 * precision: the math through TWR_MATH (sinf, ...), every constant a casadi_real. */
#include "twr_sample.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "twr_calls.h"

static const twr_lumped_pair PLANTS[TWR_N_PLANTS] = TWR_PLANT_TABLE;

/* xdot of the plant at x under v (no position rates). */
static int plant_rate(const twr_robot *robot, const casadi_real *x, const casadi_real *v,
                      casadi_real *xdot) {
  return twr_call_plant(&PLANTS[robot->plant], x, v, robot->k, xdot);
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
      st->substeps < 1 || st->encoder_counts < 0 || st->pwm_steps < 0 || !(st->v_max > 0) ||
      !(st->deadband >= 0 && st->deadband < 1) || !(st->internal_resistance >= 0))
    return TWR_INVALID_SETTINGS;
  robot->plant = st->plant;
  robot->substeps = st->substeps;
  robot->encoder_counts = st->encoder_counts;
  robot->pwm_steps = st->pwm_steps;
  robot->v_max = st->v_max;
  robot->deadband = st->deadband;
  robot->internal_resistance = st->internal_resistance;
  robot->dt = st->sample_period / st->substeps;
  memcpy(robot->p, st->p, sizeof robot->p);
  if (st->mount)
    memcpy(robot->mount, st->mount, sizeof robot->mount);
  else
    memset(robot->mount, 0, sizeof robot->mount);
  return twr_call_lumped(&PLANTS[st->plant], st->p, robot->k) ? TWR_FUNCTION_FAILED : 0;
}

/* The supply under load at the state x for the duties d (runtime.sample.supply_under_load). */
static casadi_real supply_under_load(const twr_robot *robot, const casadi_real *x,
                                     const casadi_real *d) {
  const casadi_real *p = robot->p;
  casadi_real half_track = p[TWR_P_W] / (2 * p[TWR_P_R]);
  casadi_real base = x[TWR_X_PSI_DOT] - x[TWR_X_THETA_DOT];
  casadi_real left = base + half_track * x[TWR_X_PHI_DOT];
  casadi_real right = base - half_track * x[TWR_X_PHI_DOT];
  casadi_real g = robot->internal_resistance / p[TWR_P_R_m];
  casadi_real emf = d[TWR_INPUT_V_L] * left + d[TWR_INPUT_V_R] * right;
  return (robot->v_max - g * p[TWR_P_K_b] * emf) /
         (1 + g * (d[TWR_INPUT_V_L] * d[TWR_INPUT_V_L] + d[TWR_INPUT_V_R] * d[TWR_INPUT_V_R]));
}

void twr_robot_drive(const twr_robot *robot, const casadi_real *x, const casadi_real *v,
                     casadi_real *applied) {
  casadi_real duty[TWR_N_INPUTS], supply = robot->v_max;
  int i;
  if (robot->pwm_steps == 0 && robot->deadband == 0 && robot->internal_resistance == 0) {
    memcpy(applied, v, TWR_N_INPUTS * sizeof(casadi_real)); /* ideal: what was commanded */
    return;
  }
  for (i = 0; i < TWR_N_INPUTS; ++i) {
    casadi_real d = robot->deadband;
    duty[i] = v[i] / robot->v_max;
    if (robot->pwm_steps)
      duty[i] = TWR_MATH(floor)(duty[i] * (casadi_real)robot->pwm_steps + (casadi_real)0.5) /
                (casadi_real)robot->pwm_steps;
    if (d != 0) duty[i] = duty[i] > d ? duty[i] - d : duty[i] < -d ? duty[i] + d : 0;
  }
  if (robot->internal_resistance != 0) supply = supply_under_load(robot, x, duty);
  for (i = 0; i < TWR_N_INPUTS; ++i) applied[i] = duty[i] * supply;
}

int twr_robot_advance(const twr_robot *robot, const casadi_real *v, casadi_real *s) {
  casadi_real applied[TWR_N_INPUTS];
  int i;
  twr_robot_drive(robot, s, v, applied); /* at the sample's start, held */
  for (i = 0; i < robot->substeps; ++i)
    if (rk4_step(robot, robot->dt, applied, s)) return TWR_FUNCTION_FAILED;
  return 0;
}

/* The nearest multiple of q (an encoder's reading of `angle`, q = one count). */
static casadi_real round_to(casadi_real angle, casadi_real q) {
  return TWR_MATH(floor)(angle / q + (casadi_real)0.5) * q;
}

void twr_robot_measure(const twr_robot *robot, const casadi_real *x, casadi_real noise,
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
  static const casadi_real none[TWR_N_IMU] = {0};
  casadi_real held[TWR_N_STATE], xdot[TWR_N_STATE] = {0}, applied[TWR_N_INPUTS];
  int status = 0, i;
  if (!error) error = none;
  memcpy(held, s, sizeof held);
  if (v) {
    twr_robot_drive(robot, s, v, applied);
    status = plant_rate(robot, s, applied, xdot);
  }
  else /* held still: no rates, no accelerations */
    held[TWR_X_THETA_DOT] = held[TWR_X_PSI_DOT] = held[TWR_X_PHI_DOT] = 0;
  status |= twr_call_sensors(held, xdot, robot->p, robot->mount, y);
  y[TWR_Y_GYRO_Y] += error[TWR_IMU_GYRO_Y];
  y[TWR_Y_ACC_X] += error[TWR_IMU_ACC_X];
  y[TWR_Y_ACC_Z] += error[TWR_IMU_ACC_Z];
  if (robot->encoder_counts > 0) {
    casadi_real q = TWR_TWO_PI / (casadi_real)robot->encoder_counts;
    for (i = TWR_Y_ENC_L; i <= TWR_Y_ENC_R; ++i) y[i] = round_to(y[i], q);
  }
  return status ? TWR_FUNCTION_FAILED : 0;
}

/* The IMU's errors of one sample: the gyro's bias now and the accelerometer's offsets,
 * each with its white noise of the noise row. */
static void imu_errors(const casadi_real *bias, casadi_real gyro_bias, const casadi_real *row,
                       casadi_real *error) {
  error[TWR_IMU_GYRO_Y] = gyro_bias + row[TWR_NOISE_GYRO_Y];
  error[TWR_IMU_ACC_X] = bias[TWR_IMU_ACC_X] + row[TWR_NOISE_ACC_X];
  error[TWR_IMU_ACC_Z] = bias[TWR_IMU_ACC_Z] + row[TWR_NOISE_ACC_Z];
}

/* The measurements waiting out the delay, each with the voltage held while it was read. */
enum { MEASURED = TWR_N_STATE > TWR_N_MEASUREMENTS ? TWR_N_STATE : TWR_N_MEASUREMENTS };
typedef struct {
  casadi_real measured[TWR_MAX_DELAY][MEASURED];
  casadi_real held[TWR_MAX_DELAY][TWR_N_INPUTS];
} delay_line;

static int fallen(const casadi_real *s) {
  return !(TWR_MATH(fabs)(s[TWR_X_PSI]) <= TWR_FALL_ANGLE); /* NaN counts as a fall */
}

twr_sample_record twr_sample_trajectory(casadi_real *states, casadi_real *voltages) {
  twr_sample_record record;
  memset(&record, 0, sizeof record);
  record.states = states;
  record.state_stride = TWR_N_LOOP_STATE;
  record.voltages = voltages;
  record.voltage_stride = TWR_N_INPUTS;
  return record;
}

long twr_sample_run(const twr_loop_settings *st, const twr_sample_controller *controller,
                    long n, const casadi_real *x0, const casadi_real *yd,
                    const casadi_real *phid, const casadi_real *noise,
                    const twr_sample_record *out, int *fell) {
  static const casadi_real quiet[TWR_N_NOISE] = {0};
  delay_line line;
  casadi_real x_hat[TWR_N_ESTIMATE], v_before[TWR_N_INPUTS] = {0}, error[TWR_N_IMU];
  casadi_real gyro_bias = 0;
  twr_robot robot;
  long k;
  int i, status, sensing;
  *fell = 0;
  if (!controller || !out || st->delay < 0 || st->delay >= TWR_MAX_DELAY)
    return TWR_INVALID_SETTINGS;
  sensing = controller->reads_sensors;
  if (sensing && (!st->mount || !st->sensor_bias)) return TWR_INVALID_SETTINGS;
  if ((status = twr_robot_init(&robot, st)) != 0) return status;
  memcpy(out->states, x0, TWR_N_STATE * sizeof(casadi_real));
  for (i = TWR_N_STATE; i < TWR_N_LOOP_STATE; ++i) out->states[i] = 0; /* X = Y = 0 */
  if (fallen(out->states)) { /* fallen already: at t = 0 */
    *fell = 1;
    return 0;
  }
  if (sensing) { /* from the mean of readings with the robot held still at x0 */
    casadi_real y[TWR_N_MEASUREMENTS];
    gyro_bias = st->sensor_bias[TWR_IMU_GYRO_Y];
    imu_errors(st->sensor_bias, gyro_bias, noise ? noise : quiet, error);
    if (twr_robot_read(&robot, out->states, NULL, error, y)) return TWR_FUNCTION_FAILED;
    if ((status = controller->start(controller->self, y)) != 0) return status;
  }
  for (k = 0; k < n; ++k) {
    casadi_real *now = out->states + k * out->state_stride, *s = now + out->state_stride;
    casadi_real *v = out->voltages + k * out->voltage_stride;
    casadi_real *measured = line.measured[k % TWR_MAX_DELAY];
    const casadi_real *row = noise ? noise + TWR_N_NOISE * (k + 1) : quiet;
    long seen = (k - st->delay < 0 ? 0 : k - st->delay) % TWR_MAX_DELAY;
    memcpy(line.held[k % TWR_MAX_DELAY], v_before, sizeof v_before);
    if (sensing) {
      imu_errors(st->sensor_bias, gyro_bias, row, error);
      if (twr_robot_read(&robot, now, v_before, error, measured)) return TWR_FUNCTION_FAILED;
    } else {
      twr_robot_measure(&robot, now, row[TWR_NOISE_GYRO_Y], measured);
    }
    status = controller->step(controller->self, line.measured[seen], line.held[seen],
                              yd + TWR_N_PITCH_REFERENCE * k, phid + TWR_N_YAW_REFERENCE * k,
                              v, x_hat);
    if (status < 0) return TWR_FUNCTION_FAILED;
    if (out->statuses) out->statuses[k] = status;
    if (sensing && out->estimates) {
      casadi_real *record = out->estimates + TWR_N_ESTIMATE_RECORD * k;
      memcpy(record, x_hat, TWR_N_ESTIMATE * sizeof(casadi_real));
      record[TWR_N_ESTIMATE] = gyro_bias;
    }
    if (sensing && out->readings)
      memcpy(out->readings + TWR_N_MEASUREMENTS * k, measured,
             TWR_N_MEASUREMENTS * sizeof(casadi_real));
    gyro_bias += row[TWR_NOISE_GYRO_BIAS_WALK];
    memcpy(v_before, v, sizeof v_before);
    if (s != now) memcpy(s, now, TWR_N_LOOP_STATE * sizeof(casadi_real));
    if (twr_robot_advance(&robot, v, s)) return TWR_FUNCTION_FAILED;
    if (fallen(s)) {
      *fell = 1;
      return k + 1;
    }
  }
  return n;
}
