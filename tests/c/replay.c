/* Replays recorded readings through the controller library and prints, per sample, the
 * status and the bits of the two voltages: the same program for the host and for the
 * emulated Cortex-M4F (QEMU mps2-an386, output by semihosting), so that the two float
 * builds can be compared bit for bit. replay_data.h (written by the test) holds the
 * design and the readings. */
#include <limits.h>

#include "bits.h"
#include "replay_data.h"
#include "twr_controller.h"
#include "twr_defaults.h"

/* Added to every count (in unsigned arithmetic: a counter that wraps as a long does). */
#ifndef REPLAY_OFFSET
#define REPLAY_OFFSET 0L
#endif
#define SHIFTED(count) ((long)((unsigned long)(count) + (unsigned long)(REPLAY_OFFSET)))

int main(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = REPLAY_P;
  static const casadi_real pitch[TWR_N_PITCH_GAINS] = REPLAY_PITCH_GAINS;
  static const casadi_real yaw[TWR_N_YAW_GAINS] = REPLAY_YAW_GAINS;
  static const casadi_real e[] = REPLAY_E;
  static const casadi_real at_rest[3] = REPLAY_AT_REST;
  static const long counts[REPLAY_N][2] = REPLAY_COUNTS;
  static const casadi_real imu[REPLAY_N][3] = REPLAY_IMU;
  static const casadi_real yd[TWR_N_PITCH_REFERENCE] = {0}, phid[TWR_N_YAW_REFERENCE] = {0};
  twr_controller c;
  twr_controller_config config;
  casadi_real v[TWR_N_INPUTS];
  long k;
  config.controller = REPLAY_CONTROLLER;
  config.estimator = REPLAY_ESTIMATOR;
  config.p = p;
  config.pitch_gains = pitch;
  config.yaw_gains = yaw;
  config.estimator_constants = e;
  config.sample_period = TWR_SAMPLE_PERIOD;
  config.encoder_counts = REPLAY_ENCODER_COUNTS;
  config.v_max = TWR_V_MAX;
  config.deadband = 0;
  if (twr_controller_init(&c, &config) != TWR_OK) return 3;
  if (twr_controller_start(&c, at_rest, SHIFTED(REPLAY_AT_REST_ENC_L),
                           SHIFTED(REPLAY_AT_REST_ENC_R)) != TWR_OK)
    return 4;
  for (k = 0; k < REPLAY_N; ++k) {
    twr_measurement m;
    int status;
    m.enc_l = SHIFTED(counts[k][0]);
    m.enc_r = SHIFTED(counts[k][1]);
    m.gyro_y = imu[k][0];
    m.acc_x = imu[k][1];
    m.acc_z = imu[k][2];
    status = twr_controller_step(&c, &m, yd, phid, v);
    put(status == TWR_OK ? "0 " : status == TWR_SATURATED ? "1 " : "x ");
    put_bits(v[0]);
    put_bits(v[1]);
    put("\n");
  }
  return 0;
}
