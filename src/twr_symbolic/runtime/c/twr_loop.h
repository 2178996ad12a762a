/* The plain-C closed loop of twr-symbolic: the generated plant, sensors, estimators and
 * laws in the sample of twr_sample.h (read, delay, estimate, act within +-v_max, hold
 * over RK4 substeps, fall). The plant and the laws are the generated `_lumped`
 * functions, their k computed once per run from p and the gains. No allocation. The
 * Python engines (twr_symbolic.runtime) do the same, step for step. */
#ifndef TWR_LOOP_H
#define TWR_LOOP_H

#include "twr_sample.h" /* the sample, the simulated robot (twr_robot), the return codes */

#ifdef __cplusplus
extern "C" {
#endif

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
