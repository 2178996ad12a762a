/* The whole closed loop, the controller library on the simulated robot (twr_sim_run:
 * the plant, the sensors, the estimator, the laws), for the samples of
 * closed_loop_data.h (written by the test); prints every STRIDE-th sample's state and
 * voltages as bits, then the last state. The same program for the host and the
 * emulated Cortex-M4F, in float or double. */
#include <string.h>

#include "bits.h"
#include "closed_loop_data.h"
#include "twr_sim.h"

enum { STRIDE = 10 };

static casadi_real states[LOOP_N + 1][TWR_N_LOOP_STATE], voltages[LOOP_N][TWR_N_INPUTS];
static casadi_real yd[LOOP_N][TWR_N_PITCH_REFERENCE], phid[LOOP_N][TWR_N_YAW_REFERENCE];

int main(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = LOOP_P;
  static const casadi_real pitch[TWR_N_PITCH_GAINS] = LOOP_PITCH_GAINS;
  static const casadi_real yaw[TWR_N_YAW_GAINS] = LOOP_YAW_GAINS;
  static const casadi_real e[] = LOOP_E;
  static const casadi_real mount[TWR_N_MOUNT] = LOOP_MOUNT;
  static const casadi_real bias[TWR_N_SENSOR_BIAS] = LOOP_SENSOR_BIAS;
  static const casadi_real x0[TWR_N_STATE] = LOOP_X0;
  static const casadi_real noise[LOOP_N + 1][TWR_N_NOISE] = LOOP_NOISE;
  twr_loop_settings robot;
  twr_controller_config config;
  long done, k;
  int fell, i;
  memset(&robot, 0, sizeof robot);
  robot.plant = TWR_PLANT_EXACT;
  robot.sample_period = LOOP_SAMPLE_PERIOD;
  robot.substeps = LOOP_SUBSTEPS;
  robot.v_max = LOOP_V_MAX;
  robot.pwm_steps = LOOP_PWM_STEPS;
  robot.deadband = LOOP_DEADBAND;
  robot.internal_resistance = LOOP_INTERNAL_RESISTANCE;
  robot.p = p;
  robot.encoder_counts = LOOP_ENCODER_COUNTS;
  robot.mount = mount;
  robot.sensor_bias = bias;
  config.controller = LOOP_CONTROLLER;
  config.estimator = LOOP_ESTIMATOR;
  config.p = p;
  config.pitch_gains = pitch;
  config.yaw_gains = yaw;
  config.estimator_constants = e;
  config.sample_period = LOOP_SAMPLE_PERIOD;
  config.encoder_counts = LOOP_ENCODER_COUNTS;
  config.v_max = LOOP_V_MAX;
  config.deadband = 0;
  done = twr_sim_run(&robot, &config, LOOP_N, x0, &yd[0][0], &phid[0][0], &noise[0][0],
                     &states[0][0], &voltages[0][0], NULL, NULL, &fell);
  if (done != LOOP_N || fell) return 5;
  for (k = 0; k < LOOP_N; k += STRIDE) {
    for (i = 0; i < TWR_N_LOOP_STATE; ++i) put_bits(states[k][i]);
    put_bits(voltages[k][0]);
    put_bits(voltages[k][1]);
    put("\n");
  }
  for (i = 0; i < TWR_N_LOOP_STATE; ++i) put_bits(states[LOOP_N][i]);
  put("\n");
  return 0;
}
