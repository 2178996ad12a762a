/* One sample of the closed loop, written once for the C loops: the simulated robot's
 * side (its plant, its sensors with their errors, the delay line, the hold and the
 * fall) around a controller's side that each loop gives as a twr_sample_controller.
 * twr_loop.c runs it with the generated estimator and laws, twr_sim.c with the
 * controller library; the Python engines follow the same order
 * (twr_symbolic.runtime.sample).
 *
 * Sample k at t_k = k h, with the true state s_k and the voltages v_{k-1} held over the
 * sample before (zero at the start):
 *   1. read: the measured state (the true state, its wheel angles quantized to the
 *      encoders and noise row k + 1's gyro noise on psi_dot) for a controller that reads
 *      the state; else the generated sensors at s_k under v_{k-1}, plus the gyro's bias
 *      and the accelerometer's offsets and row k + 1's noise, the encoders quantized;
 *   2. delay: the measurement joins a line of the last `delay` ones; the one of sample
 *      max(k - delay, 0) leaves it, a reading with the voltage held while it was taken;
 *   3-4. the controller's step on it: estimate and act, v_k within +-v_max;
 *   5. hold: v_k held while the plant moves on by h in `substeps` RK4 steps, the planar
 *      position alongside; the gyro's bias walks by row k + 1's step;
 *   6. fall: |psi| > pi/2 of the true state (or not a number) ends the run.
 * A controller that reads the sensors starts from the reading of the robot held still
 * at x0 (its rates zero, gravity alone) with row 0's noise: the mean of
 * TWR_INITIAL_SAMPLES readings at rest. No allocation. */
#ifndef TWR_SAMPLE_H
#define TWR_SAMPLE_H

#include "twr_generated.h"
#include "twr_layout.h" /* orders, widths, enumerations, twr_loop_settings (generated) */

#ifdef __cplusplus
extern "C" {
#endif

/* What the loop functions return besides a sample count. */
enum { TWR_INVALID_SETTINGS = -1, TWR_FUNCTION_FAILED = -2 };

/* The simulated robot alone, for a program that runs its own controller on it: the plant
 * settings->plant on the parameters settings->p, its sensors at settings->mount (NULL:
 * the axle), advanced by one sample (settings->sample_period in settings->substeps RK4
 * steps) at a time. */
typedef struct {
  int plant, substeps;
  long encoder_counts; /* 0: the encoders are not quantized */
  long pwm_steps;      /* the motor driver's duty steps; 0: continuous */
  casadi_real dt, v_max, deadband;
  casadi_real internal_resistance; /* the supply's [ohm]; 0: no sag */
  casadi_real p[TWR_N_PARAMETERS], mount[TWR_N_MOUNT];
  casadi_real k[TWR_MAX_LUMPED]; /* the plant's lumped parameters */
} twr_robot;

/* From the settings' plant, p, sample_period, substeps, encoder_counts, mount and the
 * motor driver (v_max, pwm_steps, deadband, internal_resistance).
 * Returns 0, TWR_INVALID_SETTINGS or TWR_FUNCTION_FAILED. */
int twr_robot_init(twr_robot *robot, const twr_loop_settings *settings);

/* The voltages the motors get, applied[TWR_N_INPUTS], for the commanded v at the state x
 * (TWR_N_STATE values): the duty v / v_max rounded to the nearest of the driver's
 * pwm_steps, less its deadband, times the supply, which sags through the
 * internal_resistance with the motors' current at x; v itself through an ideal driver
 * (as runtime.sample.driven). */
void twr_robot_drive(const twr_robot *robot, const casadi_real *x, const casadi_real *v,
                     casadi_real *applied);

/* One sample with v[TWR_N_INPUTS] commanded and held (through the driver): s
 * (TWR_N_LOOP_STATE values [x, X, Y]) moves on by the sample period. Returns 0 or
 * TWR_FUNCTION_FAILED. */
int twr_robot_advance(const twr_robot *robot, const casadi_real *v, casadi_real *s);

/* The readings y[TWR_N_MEASUREMENTS] (TWR_Y_* order, the encoders quantized) at the state
 * s with v commanded (the accelerometer reads the plant's accelerations under v, through
 * the driver), or with
 * v = NULL of the robot held still at s's angles; error (TWR_N_IMU values, TWR_IMU_*
 * order; NULL: none) is added to the IMU's readings. Returns 0 or TWR_FUNCTION_FAILED. */
int twr_robot_read(const twr_robot *robot, const casadi_real *s, const casadi_real *v,
                   const casadi_real *error, casadi_real *y);

/* The state as a controller that reads it measures it: s's wheel angles quantized to the
 * robot's encoders (and theta, phi rebuilt from them), `noise` added to psi_dot. */
void twr_robot_measure(const twr_robot *robot, const casadi_real *s, casadi_real noise,
                       casadi_real *measured);

/* A controller's side of the sample, for twr_sample_run. */
typedef struct {
  /* 1: it reads the sensors (TWR_N_MEASUREMENTS readings, the encoders in rad);
   * 0: the measured state (TWR_N_STATE values). */
  int reads_sensors;
  /* From the reading of the robot held still (reads_sensors only): 0, or a negative
   * code (TWR_INVALID_SETTINGS: the controller refuses to start). */
  int (*start)(void *self, const casadi_real *y);
  /* One sample: `seen` the measurement leaving the delay line and `held` the voltage
   * held while it was read; the references yd, phid -> v (TWR_N_INPUTS) and, for a
   * controller that reads the sensors, its estimate x_hat (TWR_N_ESTIMATE). Returns a
   * status >= 0 (recorded), or TWR_FUNCTION_FAILED. */
  int (*step)(void *self, const casadi_real *seen, const casadi_real *held,
              const casadi_real *yd, const casadi_real *phid, casadi_real *v,
              casadi_real *x_hat);
  void *self;
} twr_sample_controller;

/* Where a run goes: state k at states[k * state_stride] (TWR_N_LOOP_STATE values; stride
 * 0: one row, overwritten), the voltages of sample k at voltages[k * voltage_stride]
 * (TWR_N_INPUTS); with a controller that reads the sensors, the record of sample k at
 * estimates[k * TWR_N_ESTIMATE_RECORD] ([x_hat, the true gyro bias]) and the readings at
 * readings[k * TWR_N_MEASUREMENTS] (before any delay), each if not NULL; each step's
 * status at statuses[k] if not NULL. */
typedef struct {
  casadi_real *states;
  long state_stride;
  casadi_real *voltages;
  long voltage_stride;
  casadi_real *estimates, *readings;
  int *statuses;
} twr_sample_record;

/* The record of a whole trajectory: every state into states, every sample's voltages
 * into voltages (strides of a row), nothing else (the other pointers NULL). */
twr_sample_record twr_sample_trajectory(casadi_real *states, casadi_real *voltages);

/* Runs n samples from x0 (TWR_N_STATE values) of the robot `settings` describes (plant,
 * p, sample_period, substeps, encoder_counts, delay, mount and sensor_bias) under
 * `controller`. yd: n x TWR_N_PITCH_REFERENCE, phid: n x TWR_N_YAW_REFERENCE references
 * (row-major, one row per sample); noise: (n + 1) x TWR_N_NOISE rows (TWR_NOISE_* order;
 * row 0 the start's, row k + 1 sample k's), or NULL for none. Returns the number of
 * samples done (n unless the robot fell; then *fell = 1; 0 when x0 is already past the
 * fall angle), TWR_INVALID_SETTINGS (also when the controller refuses to start), or
 * TWR_FUNCTION_FAILED. */
long twr_sample_run(const twr_loop_settings *settings, const twr_sample_controller *controller,
                    long n, const casadi_real *x0, const casadi_real *yd,
                    const casadi_real *phid, const casadi_real *noise,
                    const twr_sample_record *record, int *fell);

#ifdef __cplusplus
}
#endif

#endif /* TWR_SAMPLE_H */
