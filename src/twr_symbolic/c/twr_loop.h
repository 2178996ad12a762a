/* The plain-C closed loop of twr-symbolic: generated plant and controllers, zero-order
 * hold, RK4, voltage saturation, sensor models, fall detection. No allocation.
 *
 * Each sample k at t_k = k h: measure (quantized wheel angles, gyro noise on psi_dot,
 * a delay of `delay` samples); u1 = pitch law, u2 = yaw law; v_l = (u1 - u2) / 2,
 * v_r = (u1 + u2) / 2, each clipped to +-v_max; RK4 over [t_k, t_k + h] in
 * `substeps` steps with v held, the planar position integrated alongside; a fall
 * (|psi| > pi/2) ends the run. The plant and the laws are the generated `_lumped`
 * functions, their k computed once per run from p and the gains. The Python runtime
 * (twr_symbolic.runtime) does the same, step for step. */
#ifndef TWR_LOOP_H
#define TWR_LOOP_H

#include "twr_generated.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { TWR_PLANT_LINEAR = 0, TWR_PLANT_PAPER = 1, TWR_PLANT_EXACT = 2 };
enum { TWR_LQR = 0, TWR_BACKSTEPPING = 1 };
enum { TWR_MAX_DELAY = 64, TWR_LOOP_STATE = 8 };

typedef struct {
  int plant;                       /* TWR_PLANT_* */
  int controller;                  /* TWR_LQR (gains = K) or TWR_BACKSTEPPING (gains = c) */
  casadi_real sample_period;       /* h [s] */
  int substeps;                    /* RK4 steps per sample, >= 1 */
  casadi_real v_max;               /* saturation of each motor voltage [V] */
  const casadi_real *p;            /* 18 plant parameters (order of parameters.NAMES) */
  const casadi_real *pitch_gains;  /* 4 */
  const casadi_real *yaw_gains;    /* 2 */
  long encoder_counts;             /* counts per wheel revolution; 0: exact angles */
  int delay;                       /* samples between measuring and acting, < TWR_MAX_DELAY */
} twr_loop_settings;

/* Runs n samples from x0 = [theta, psi, theta_dot, psi_dot, phi, phi_dot].
 * yd: n x 5 flat-output references, phid: n x 3 yaw references (row-major, one row
 * per sample); gyro_noise: n values added to psi_dot, or NULL.
 * states: (n + 1) x 8 output rows [x (6), X, Y]; voltages: n x 2 rows [v_l, v_r].
 * Returns the number of samples done (n unless the robot fell; then *fell = 1; 0 when
 * x0 is already past the fall angle), or -1 for invalid settings. */
long twr_loop_run(const twr_loop_settings *settings, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid,
                  const casadi_real *gyro_noise, casadi_real *states,
                  casadi_real *voltages, int *fell);

/* Runs `runs` loops that differ in their parameters (p: runs x 18 rows, replacing
 * settings->p) and initial states (x0: runs x 6), sharing the references; gyro_noise:
 * runs x n values, or NULL. Stores no trajectory: final_states (runs x 8) gets each
 * run's last state, done and fell what twr_loop_run returns and sets. Returns 0, or -1
 * for invalid settings. For batches on several cores: one call per thread. */
int twr_loop_batch(const twr_loop_settings *settings, long runs, long n, const casadi_real *x0,
                   const casadi_real *p, const casadi_real *yd, const casadi_real *phid,
                   const casadi_real *gyro_noise, casadi_real *final_states, long *done,
                   int *fell);

#ifdef __cplusplus
}
#endif

#endif /* TWR_LOOP_H */
