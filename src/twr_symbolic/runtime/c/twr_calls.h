/* The generated functions as the C runtime calls them: tables indexed by the layout's
 * enumerations, and one call of each kind, written once for the closed loops
 * (twr_sample.c, twr_loop.c) and the controller library (twr_controller.c). Every call
 * passes TWR_N_ARG argument and TWR_N_RES result pointers in the slots of twr_layout.h
 * (TWR_ARG_<KIND>_<SLOT>, TWR_RES_<KIND>_<SLOT>) and no work memory, as regeneration
 * checks each generated function allows. Internal to the runtime. */
#ifndef TWR_CALLS_H
#define TWR_CALLS_H

#include <stddef.h>
#include <string.h>

#include "twr_generated.h"
#include "twr_layout.h"

typedef int (*twr_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                            casadi_real *w, int mem);

/* A generated pair: k = of_inputs(p or gains), once; then apply(..., k). */
typedef struct {
  twr_function of_inputs, apply;
  const casadi_int *(*k_sparsity)(casadi_int);
} twr_lumped_pair;

/* A generated estimator: z = init(y, p, e); (z, x_hat) = step(z, y, v, p, e).
 * All three are null for an estimator the image does not link (TWR_LINK_<NAME> = 0). */
typedef struct {
  twr_function init, step;
  const casadi_int *(*step_sparsity_in)(casadi_int);
} twr_estimator_pair;

#define TWR_PAIR_(of_inputs, apply) {of_inputs, apply, of_inputs##_sparsity_out},
#define TWR_ESTIMATOR_(NAME, init, step)                                                      \
  {TWR_LINK_##NAME ? init : 0, TWR_LINK_##NAME ? step : 0,                                    \
   TWR_LINK_##NAME ? step##_sparsity_in : 0},

/* Initializers: indexed by TWR_PLANT_*, by TWR_LQR / TWR_BACKSTEPPING, and by
 * TWR_ESTIMATOR_* - 1 (NONE has no functions). */
#define TWR_PLANT_TABLE {TWR_PLANT_PAIRS(TWR_PAIR_)}
#define TWR_PITCH_LAW_TABLE {TWR_PITCH_LAW_PAIRS(TWR_PAIR_)}
#define TWR_YAW_LAW_TABLE {TWR_YAW_LAW_PAIRS(TWR_PAIR_)}
#define TWR_ESTIMATOR_TABLE {TWR_ESTIMATOR_PAIRS(TWR_ESTIMATOR_)}

/* The calls: each returns the generated function's status (0: success). Static inline,
 * so that a unit that includes this header and uses a few of them compiles the rest to
 * nothing. */

/* k of `pair` from `in` (parameters or gains); nonzero if k does not fit in
 * TWR_MAX_LUMPED values or the generated function fails. */
static inline int twr_call_lumped(const twr_lumped_pair *pair, const casadi_real *in,
                                  casadi_real *k) {
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  if (pair->k_sparsity(TWR_RES_LUMPED_K)[0] > TWR_MAX_LUMPED) return 1;
  arg[TWR_ARG_LUMPED_IN] = in;
  res[TWR_RES_LUMPED_K] = k;
  return pair->of_inputs(arg, res, NULL, NULL, 0);
}

/* xdot of a lumped plant at x under v. */
static inline int twr_call_plant(const twr_lumped_pair *pair, const casadi_real *x,
                                 const casadi_real *v, const casadi_real *k, casadi_real *xdot) {
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  arg[TWR_ARG_PLANT_X] = x;
  arg[TWR_ARG_PLANT_V] = v;
  arg[TWR_ARG_PLANT_K] = k;
  res[TWR_RES_PLANT_XDOT] = xdot;
  return pair->apply(arg, res, NULL, NULL, 0);
}

/* u of a lumped law at its part of the state x with its reference r. */
static inline int twr_call_law(const twr_lumped_pair *pair, const casadi_real *x,
                               const casadi_real *r, const casadi_real *k, casadi_real *u) {
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  arg[TWR_ARG_LAW_X] = x;
  arg[TWR_ARG_LAW_REFERENCE] = r;
  arg[TWR_ARG_LAW_K] = k;
  res[TWR_RES_LAW_U] = u;
  return pair->apply(arg, res, NULL, NULL, 0);
}

/* The pitch and yaw laws on x (TWR_N_STATE): u = [u1, u2] (TWR_N_LAW_OUTPUTS), mixed
 * into v = [v_l, v_r] and each clipped to +-v_max; *clipped is set when a voltage was. */
static inline int twr_call_laws(const twr_lumped_pair *pitch, const casadi_real *k_pitch,
                                const twr_lumped_pair *yaw, const casadi_real *k_yaw,
                                const casadi_real *x, const casadi_real *yd,
                                const casadi_real *phid, casadi_real v_max, casadi_real *u,
                                casadi_real *v, int *clipped) {
  casadi_real mixed[TWR_N_INPUTS];
  int status = twr_call_law(pitch, x, yd, k_pitch, &u[TWR_U1]), i;
  status |= twr_call_law(yaw, x + TWR_N_PITCH_STATE, phid, k_yaw, &u[TWR_U2]);
  mixed[TWR_INPUT_V_L] = (u[TWR_U1] - u[TWR_U2]) / 2;
  mixed[TWR_INPUT_V_R] = (u[TWR_U1] + u[TWR_U2]) / 2;
  for (i = 0; i < TWR_N_INPUTS; ++i) {
    if (mixed[i] > v_max || mixed[i] < -v_max) *clipped = 1;
    v[i] = mixed[i] > v_max ? v_max : (mixed[i] < -v_max ? -v_max : mixed[i]);
  }
  return status;
}

/* The generated sensors: y at x with the accelerations xdot, the IMU at mount. */
static inline int twr_call_sensors(const casadi_real *x, const casadi_real *xdot,
                                   const casadi_real *p, const casadi_real *mount,
                                   casadi_real *y) {
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  arg[TWR_ARG_SENSORS_X] = x;
  arg[TWR_ARG_SENSORS_XDOT] = xdot;
  arg[TWR_ARG_SENSORS_P] = p;
  arg[TWR_ARG_SENSORS_MOUNT] = mount;
  res[TWR_RES_SENSORS_Y] = y;
  return TWR_SENSORS(arg, res, NULL, NULL, 0);
}

/* The estimator's z from the mean y of readings at rest. */
static inline int twr_call_init(const twr_estimator_pair *pair, const casadi_real *y,
                                const casadi_real *p, const casadi_real *e, casadi_real *z) {
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  arg[TWR_ARG_INIT_Y] = y;
  arg[TWR_ARG_INIT_P] = p;
  arg[TWR_ARG_INIT_E] = e;
  res[TWR_RES_INIT_Z] = z;
  return pair->init(arg, res, NULL, NULL, 0);
}

/* One estimator step from the reading y and the voltage v held while it was taken:
 * z <- z_next, x_hat (TWR_N_ESTIMATE). */
static inline int twr_call_step(const twr_estimator_pair *pair, casadi_real *z,
                                const casadi_real *y, const casadi_real *v,
                                const casadi_real *p, const casadi_real *e, casadi_real *x_hat) {
  casadi_real next[TWR_MAX_ESTIMATOR_STATE];
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  int status;
  arg[TWR_ARG_STEP_Z] = z;
  arg[TWR_ARG_STEP_Y] = y;
  arg[TWR_ARG_STEP_V] = v;
  arg[TWR_ARG_STEP_P] = p;
  arg[TWR_ARG_STEP_E] = e;
  res[TWR_RES_STEP_Z_NEXT] = next;
  res[TWR_RES_STEP_X_HAT] = x_hat;
  status = pair->step(arg, res, NULL, NULL, 0);
  memcpy(z, next, (size_t)pair->step_sparsity_in(TWR_ARG_STEP_Z)[0] * sizeof(casadi_real));
  return status;
}

/* One sample of the driving commands: s <- s_next, the references yd and phid. */
static inline int twr_call_drive(casadi_real *s, const casadi_real *command,
                                 const casadi_real *settings, casadi_real *yd,
                                 casadi_real *phid) {
  casadi_real next[TWR_N_DRIVE_STATE];
  const casadi_real *arg[TWR_N_ARG];
  casadi_real *res[TWR_N_RES];
  int status;
  arg[TWR_ARG_DRIVE_S] = s;
  arg[TWR_ARG_DRIVE_COMMAND] = command;
  arg[TWR_ARG_DRIVE_SETTINGS] = settings;
  res[TWR_RES_DRIVE_S_NEXT] = next;
  res[TWR_RES_DRIVE_YD] = yd;
  res[TWR_RES_DRIVE_PHID] = phid;
  status = TWR_DRIVE(arg, res, NULL, NULL, 0);
  memcpy(s, next, sizeof next);
  return status;
}

#endif /* TWR_CALLS_H */
