/* The controller library on the simulated robot; see twr_sim.h. */
#include "twr_sim.h"

#include <math.h>
#include <string.h>

/* The library as the sample's controller: its readings in whole counts, as a firmware
 * has them, and the log's records. */
typedef struct {
  twr_controller controller;
  casadi_real quantum;
  twr_log_record *records;
  long k;
} library;

/* The nearest whole count of an encoder reading y (a multiple of q); 0 and *bad if y is
 * not a number or beyond a long's range (a diverged simulation, stopped by the caller). */
static long counts(casadi_real y, casadi_real q, int *bad) {
  casadi_real c = TWR_MATH(floor)(y / q + (casadi_real)0.5);
  if (!(TWR_MATH(fabs)(c) < (casadi_real)1e9)) {
    *bad = 1;
    return 0;
  }
  return (long)c;
}

static int start(void *self, const casadi_real *y) {
  library *lib = self;
  casadi_real imu[TWR_N_IMU];
  int bad = 0;
  long left = counts(y[TWR_Y_ENC_L], lib->quantum, &bad);
  long right = counts(y[TWR_Y_ENC_R], lib->quantum, &bad);
  imu[TWR_IMU_GYRO_Y] = y[TWR_Y_GYRO_Y];
  imu[TWR_IMU_ACC_X] = y[TWR_Y_ACC_X];
  imu[TWR_IMU_ACC_Z] = y[TWR_Y_ACC_Z];
  if (bad || twr_controller_start(&lib->controller, imu, left, right) != TWR_OK)
    return TWR_INVALID_SETTINGS;
  return 0;
}

/* A firmware knows only the voltage it applied last: a late reading's own (`held`) is
 * the simulation's, not the library's. */
static int step(void *self, const casadi_real *seen, const casadi_real *held,
                const casadi_real *yd, const casadi_real *phid, casadi_real *v,
                casadi_real *x_hat) {
  library *lib = self;
  twr_measurement m;
  int status, bad = 0;
  (void)held;
  if (lib->controller.estimator == TWR_ESTIMATOR_NONE)
    return twr_controller_act(&lib->controller, seen, yd, phid, v);
  m.enc_l = counts(seen[TWR_Y_ENC_L], lib->quantum, &bad);
  m.enc_r = counts(seen[TWR_Y_ENC_R], lib->quantum, &bad);
  if (bad) return TWR_FUNCTION_FAILED;
  m.gyro_y = seen[TWR_Y_GYRO_Y];
  m.acc_x = seen[TWR_Y_ACC_X];
  m.acc_z = seen[TWR_Y_ACC_Z];
  status = twr_controller_step(&lib->controller, &m, yd, phid, v);
  memcpy(x_hat, twr_controller_estimate(&lib->controller), TWR_N_ESTIMATE * sizeof(casadi_real));
  if (lib->records) {
    twr_log_record *r = &lib->records[lib->k];
    r->k = (unsigned long)lib->k;
    r->m = m;
    memcpy(r->v, v, sizeof r->v);
  }
  ++lib->k;
  return status == TWR_FAILED ? TWR_FUNCTION_FAILED : status;
}

long twr_sim_run(const twr_loop_settings *robot, const twr_controller_config *config, long n,
                 const casadi_real *x0, const casadi_real *yd, const casadi_real *phid,
                 const casadi_real *noise, casadi_real *states, casadi_real *voltages,
                 int *statuses, twr_log_record *records, int *fell) {
  library lib;
  twr_sample_controller side;
  twr_sample_record out;
  *fell = 0;
  if (!robot || !config || robot->encoder_counts < 1 || !robot->sensor_bias ||
      config->encoder_counts != robot->encoder_counts)
    return TWR_INVALID_SETTINGS;
  if (twr_controller_init(&lib.controller, config) != TWR_OK) return TWR_INVALID_SETTINGS;
  lib.quantum = TWR_TWO_PI / (casadi_real)robot->encoder_counts;
  lib.records = records;
  lib.k = 0;
  side.reads_sensors = config->estimator != TWR_ESTIMATOR_NONE;
  side.start = start;
  side.step = step;
  side.self = &lib;
  out = twr_sample_trajectory(states, voltages);
  out.statuses = statuses;
  return twr_sample_run(robot, &side, n, x0, yd, phid, noise, &out, fell);
}
