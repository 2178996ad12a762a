/* The controller library on the simulated robot; see twr_sim.h. */
#include "twr_sim.h"

#include <math.h>
#include <string.h>

/* The nearest whole count of an encoder reading y (a multiple of q); 0 if y is not a
 * number or beyond a long's range (a diverged simulation, stopped by the caller). */
static long counts(casadi_real y, casadi_real q, int *bad) {
  casadi_real c = TWR_MATH(floor)(y / q + (casadi_real)0.5);
  if (!(TWR_MATH(fabs)(c) < (casadi_real)1e9)) {
    *bad = 1;
    return 0;
  }
  return (long)c;
}

/* The errors added to [gyro_y, acc_x, acc_z]: the biases and one noise row. */
static void errors(const twr_loop_settings *robot, casadi_real gyro_bias,
                   const casadi_real *noise, casadi_real *error) {
  error[0] = gyro_bias + noise[TWR_NOISE_GYRO_Y];
  error[1] = robot->sensor_bias[1] + noise[TWR_NOISE_ACC_X];
  error[2] = robot->sensor_bias[2] + noise[TWR_NOISE_ACC_Z];
}

long twr_sim_run(const twr_loop_settings *robot, const twr_controller_config *config, long n,
                 const casadi_real *x0, const casadi_real *yd, const casadi_real *phid,
                 const casadi_real *noise, casadi_real *states, casadi_real *voltages,
                 int *statuses, twr_log_record *records, int *fell) {
  static const casadi_real quiet[TWR_N_NOISE] = {0};
  casadi_real y[TWR_N_MEASUREMENTS], error[3], q, gyro_bias;
  casadi_real v_before[TWR_N_INPUTS] = {0};
  twr_controller c;
  twr_robot plant;
  int i, status, estimated, bad = 0;
  long k;
  *fell = 0;
  if (!robot || !config || robot->encoder_counts < 1 || !robot->sensor_bias ||
      config->encoder_counts != robot->encoder_counts)
    return TWR_INVALID_SETTINGS;
  if ((status = twr_robot_init(&plant, robot)) != 0) return status;
  if (twr_controller_init(&c, config) != TWR_OK) return TWR_INVALID_SETTINGS;
  estimated = config->estimator != TWR_ESTIMATOR_NONE;
  q = TWR_TWO_PI / (casadi_real)robot->encoder_counts;
  gyro_bias = robot->sensor_bias[0];
  memcpy(states, x0, TWR_N_STATE * sizeof(casadi_real));
  for (i = TWR_N_STATE; i < TWR_N_LOOP_STATE; ++i) states[i] = 0;
  if (!(TWR_MATH(fabs)(states[TWR_X_PSI]) <= TWR_FALL_ANGLE)) {
    *fell = 1;
    return 0;
  }
  if (estimated) {
    casadi_real imu[3];
    errors(robot, gyro_bias, noise ? noise : quiet, error);
    if (twr_robot_read(&plant, states, NULL, error, y)) return TWR_FUNCTION_FAILED;
    imu[0] = y[TWR_Y_GYRO_Y];
    imu[1] = y[TWR_Y_ACC_X];
    imu[2] = y[TWR_Y_ACC_Z];
    if (twr_controller_start(&c, imu, (casadi_real)counts(y[TWR_Y_ENC_L], q, &bad),
                             (casadi_real)counts(y[TWR_Y_ENC_R], q, &bad)) != TWR_OK ||
        bad)
      return TWR_INVALID_SETTINGS;
  }
  for (k = 0; k < n; ++k) {
    casadi_real *now = states + TWR_N_LOOP_STATE * k, *s = now + TWR_N_LOOP_STATE;
    casadi_real *v = voltages + TWR_N_INPUTS * k;
    const casadi_real *r = yd + TWR_N_PITCH_REFERENCE * k, *rphi = phid + TWR_N_YAW_REFERENCE * k;
    if (estimated) {
      twr_measurement m;
      errors(robot, gyro_bias, noise ? noise + TWR_N_NOISE * (k + 1) : quiet, error);
      if (twr_robot_read(&plant, now, v_before, error, y)) return TWR_FUNCTION_FAILED;
      m.enc_l = counts(y[TWR_Y_ENC_L], q, &bad);
      m.enc_r = counts(y[TWR_Y_ENC_R], q, &bad);
      if (bad) return TWR_FUNCTION_FAILED;
      m.gyro_y = y[TWR_Y_GYRO_Y];
      m.acc_x = y[TWR_Y_ACC_X];
      m.acc_z = y[TWR_Y_ACC_Z];
      status = twr_controller_step(&c, &m, r, rphi, v);
      if (noise) gyro_bias += noise[TWR_N_NOISE * (k + 1) + TWR_NOISE_GYRO_BIAS_WALK];
      if (records) {
        records[k].k = k;
        records[k].m = m;
        memcpy(records[k].v, v, sizeof records[k].v);
      }
    } else {
      status = twr_controller_act(&c, now, r, rphi, v);
    }
    if (status == TWR_FAILED) return TWR_FUNCTION_FAILED;
    if (statuses) statuses[k] = status;
    memcpy(v_before, v, sizeof v_before);
    memcpy(s, now, TWR_N_LOOP_STATE * sizeof(casadi_real));
    if (twr_robot_advance(&plant, v, s)) return TWR_FUNCTION_FAILED;
    if (!(TWR_MATH(fabs)(s[TWR_X_PSI]) <= TWR_FALL_ANGLE)) {
      *fell = 1;
      return k + 1;
    }
  }
  return n;
}
