/* Drives the controller library far: a robot rolling upright at a constant speed, 3
 * counts every 4 samples on both wheels (13 rad/s, 0.5 m/s on the paper robot), for
 * DRIVE_COUNTS counts, its readings and the references made exactly (in whole counts,
 * then in double) whatever the build's casadi_real, so that a float and a double build
 * are given the same numbers. With REBASE=1 the library's origin moves by whole turns
 * (twr_controller_rebase) and the references with it. Prints every EVERY-th sample's
 * voltages, then the whole turns moved. */
#include <stdio.h>

#include "twr_controller.h"
#include "twr_defaults.h"

#ifndef DRIVE_COUNTS
#define DRIVE_COUNTS 1000000L
#endif
#ifndef REBASE
#define REBASE 1
#endif
#ifndef ESTIMATOR
#define ESTIMATOR KALMAN
#endif
#define EVERY 1000
#define CONCATENATE_(a, b) a##b
#define CONCATENATE(a, b) CONCATENATE_(a, b)

int main(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real pitch[TWR_N_PITCH_GAINS] = TWR_BACKSTEPPING_PITCH_C;
  static const casadi_real yaw[TWR_N_YAW_GAINS] = TWR_BACKSTEPPING_YAW_C;
  static const casadi_real e[] = CONCATENATE(CONCATENATE(TWR_, ESTIMATOR), _E);
  static const double drive[TWR_N_DRIVE_SETTINGS] = TWR_DRIVE_SETTINGS;
  static const casadi_real phid[TWR_N_YAW_REFERENCE] = {0};
  const double quantum = 6.283185307179586 / (double)TWR_ENCODER_COUNTS;
  const double c_theta = drive[TWR_DRIVE_FLAT_PER_METRE] * (double)p[TWR_P_R];
  casadi_real at_rest[TWR_N_IMU] = {0}, yd[TWR_N_PITCH_REFERENCE] = {0}, v[TWR_N_INPUTS];
  twr_controller c;
  twr_controller_config config;
  long k, samples = DRIVE_COUNTS / 3 * 4, turns = 0;
  config.controller = TWR_BACKSTEPPING;
  config.estimator = CONCATENATE(TWR_ESTIMATOR_, ESTIMATOR);
  config.p = p;
  config.pitch_gains = pitch;
  config.yaw_gains = yaw;
  config.estimator_constants = e;
  config.sample_period = TWR_SAMPLE_PERIOD;
  config.encoder_counts = TWR_ENCODER_COUNTS;
  config.v_max = TWR_V_MAX;
  config.deadband = 0;
  at_rest[TWR_IMU_ACC_Z] = p[TWR_P_g]; /* upright: gravity alone */
  if (twr_controller_init(&c, &config) != TWR_OK) return 3;
  if (twr_controller_start(&c, at_rest, 0, 0) != TWR_OK) return 4;
  yd[1] = (casadi_real)(c_theta * 0.75 * quantum / (double)TWR_SAMPLE_PERIOD);
  for (k = 0; k < samples; ++k) {
    twr_measurement m;
    int status;
    /* the reference: 3k/4 counts less the turns moved, in double */
    long quarters = 3 * k - 4 * turns * (long)TWR_ENCODER_COUNTS;
    m.enc_l = m.enc_r = (3 * k + 2) / 4; /* the counts, rounded */
    m.gyro_y = m.acc_x = 0;
    m.acc_z = p[TWR_P_g];
    yd[0] = (casadi_real)(c_theta * (double)quarters * quantum / 4.0);
    status = twr_controller_step(&c, &m, yd, phid, v);
    if (status != TWR_OK && status != TWR_SATURATED) return 5;
    if (k % EVERY == 0) printf("%ld %.9e %.9e\n", k, (double)v[0], (double)v[1]);
#if REBASE
    turns += twr_controller_rebase(&c);
#endif
  }
  printf("turns %ld\n", turns);
  return 0;
}
