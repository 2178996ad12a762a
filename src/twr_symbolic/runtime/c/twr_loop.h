/* The plain-C closed loop of twr-symbolic: generated plant and controllers, zero-order
 * hold, RK4, voltage saturation, sensor models, estimators, fall detection. No
 * allocation.
 *
 * Each sample k at t_k = k h: measure (TWR_ESTIMATOR_NONE: the true state, with
 * quantized wheel angles and gyro noise on psi_dot; else the generated sensors with
 * their biases and noise, the encoders quantized, turned into an estimate by the
 * generated estimator's step from the readings and the voltages of the sample
 * before), a delay of `delay` samples; u1 = pitch law, u2 = yaw law; v_l = (u1 - u2) / 2,
 * v_r = (u1 + u2) / 2, each clipped to +-v_max; RK4 over [t_k, t_k + h] in
 * `substeps` steps with v held, the planar position integrated alongside; a fall
 * (|psi| > pi/2) ends the run. The plant and the laws are the generated `_lumped`
 * functions, their k computed once per run from p and the gains. The Python runtime
 * (twr_symbolic.runtime) does the same, step for step. */
#ifndef TWR_LOOP_H
#define TWR_LOOP_H

#include "twr_generated.h"
#include "twr_layout.h" /* orders, widths, enumerations, twr_loop_settings (generated) */

#ifdef __cplusplus
extern "C" {
#endif

/* What the loop functions return besides a sample count. */
enum { TWR_INVALID_SETTINGS = -1, TWR_FUNCTION_FAILED = -2 };

/* Runs n samples from x0 (TWR_N_STATE values in TWR_X_* order).
 * yd: n x TWR_N_PITCH_REFERENCE flat-output references, phid: n x TWR_N_YAW_REFERENCE
 * yaw references (row-major, one row per sample); noise: (n + 1) x TWR_N_NOISE rows
 * (TWR_NOISE_* order; row 0 the estimator's initialisation's, row k + 1 sample k's;
 * without an estimator only TWR_NOISE_GYRO_Y, added to psi_dot), or NULL for none.
 * states: (n + 1) x TWR_N_LOOP_STATE output rows [x, X, Y]; voltages: n x TWR_N_INPUTS
 * rows [v_l, v_r]; estimates: n x TWR_N_ESTIMATE_RECORD rows [x_hat, gyro bias
 * estimated, true gyro bias] with an estimator, or NULL.
 * Returns the number of samples done (n unless the robot fell; then *fell = 1; 0 when
 * x0 is already past the fall angle), TWR_INVALID_SETTINGS, or TWR_FUNCTION_FAILED
 * when a generated function returned an error. */
long twr_loop_run(const twr_loop_settings *settings, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid, const casadi_real *noise,
                  casadi_real *states, casadi_real *voltages, casadi_real *estimates,
                  int *fell);

/* The simulated robot alone, for a program that runs its own controller on it (the
 * controller library, in twr_demo.c): the plant settings->plant on the parameters
 * settings->p, its sensors at settings->mount (NULL: the axle), advanced by one sample
 * (settings->sample_period in settings->substeps RK4 steps) at a time. */
typedef struct {
  int plant, substeps;
  long encoder_counts; /* 0: the encoders are not quantized */
  casadi_real dt;
  casadi_real p[TWR_N_PARAMETERS], mount[TWR_N_MOUNT];
  casadi_real k[TWR_MAX_LUMPED]; /* the plant's lumped parameters */
} twr_robot;

/* From the settings' plant, p, sample_period, substeps, encoder_counts and mount.
 * Returns 0, TWR_INVALID_SETTINGS or TWR_FUNCTION_FAILED. */
int twr_robot_init(twr_robot *robot, const twr_loop_settings *settings);

/* One sample with v[TWR_N_INPUTS] held: s (TWR_N_LOOP_STATE values [x, X, Y]) moves on
 * by the sample period. Returns 0 or TWR_FUNCTION_FAILED. */
int twr_robot_advance(const twr_robot *robot, const casadi_real *v, casadi_real *s);

/* The readings y[TWR_N_MEASUREMENTS] (TWR_Y_* order, the encoders quantized) at the state
 * s with v held (the accelerometer reads the plant's accelerations under v), or with
 * v = NULL of the robot held still at s's angles; error (NULL: none) is added to
 * [gyro_y, acc_x, acc_z]. Returns 0 or TWR_FUNCTION_FAILED. */
int twr_robot_read(const twr_robot *robot, const casadi_real *s, const casadi_real *v,
                   const casadi_real *error, casadi_real *y);

/* Runs `runs` loops that differ in their parameters (p: runs x TWR_N_PARAMETERS rows,
 * replacing settings->p) and initial states (x0: runs x TWR_N_STATE), sharing the
 * references; noise: runs x (n + 1) x TWR_N_NOISE values, or NULL. Stores no trajectory: final_states
 * (runs x TWR_N_LOOP_STATE) gets each run's last state, done and fell what
 * twr_loop_run returns and sets. Returns 0, or the first error code of a run. For
 * batches on several cores: one call per thread. */
int twr_loop_batch(const twr_loop_settings *settings, long runs, long n, const casadi_real *x0,
                   const casadi_real *p, const casadi_real *yd, const casadi_real *phid,
                   const casadi_real *noise, casadi_real *final_states, long *done,
                   int *fell);

#ifdef __cplusplus
}
#endif

#endif /* TWR_LOOP_H */
