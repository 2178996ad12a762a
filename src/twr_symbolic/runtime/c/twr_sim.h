/* The controller library on the simulated robot: the firmware's calls, in a loop with
 * the generated plant and sensors in place of the hardware. twr_demo runs it on the
 * host, and the tests run it on an emulated Cortex-M4F.
 *
 * The sample is twr_sample.h's, with the library as the controller: each sample the
 * robot's readings (the generated sensors, the accelerometer under the voltages held
 * since the sample before, plus biases and the noise row k + 1; the encoders in whole
 * counts) go to twr_controller_step, whose voltages are held for one sample on the
 * plant (RK4); it starts from one reading with the robot held still at x0 (noise row
 * 0). Without an estimator (config->estimator NONE) twr_controller_act acts on the state
 * the C loop measures (its wheel angles quantized to the encoders). With a delay, a late
 * reading reaches the library as it would a firmware, which steps its estimator with the
 * voltage it applied last. A fall of the true state (|psi| > pi/2) ends the run. */
#ifndef TWR_SIM_H
#define TWR_SIM_H

#include "twr_controller.h"
#include "twr_log.h"
#include "twr_sample.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Runs n samples from x0 (TWR_N_STATE values) of the robot described by `robot`'s
 * plant, p, sample_period, substeps, encoder_counts (>= 1, the controller's too), delay,
 * mount and sensor_bias (its other fields are the controller's, and unused) under the
 * controller `config`.
 * yd, phid, noise, states and voltages as for twr_loop_run (noise may be NULL);
 * statuses (n values, or NULL) gets each step's status, and records (n, or NULL; with an
 * estimator) the readings and voltages of each sample, as the robot's log holds them.
 * Returns the number of samples
 * done (n unless the robot fell; then *fell = 1), TWR_INVALID_SETTINGS (also when the
 * controller refuses its configuration or its start), or TWR_FUNCTION_FAILED. */
long twr_sim_run(const twr_loop_settings *robot, const twr_controller_config *config, long n,
                 const casadi_real *x0, const casadi_real *yd, const casadi_real *phid,
                 const casadi_real *noise, casadi_real *states, casadi_real *voltages,
                 int *statuses, twr_log_record *records, int *fell);

#ifdef __cplusplus
}
#endif

#endif /* TWR_SIM_H */
