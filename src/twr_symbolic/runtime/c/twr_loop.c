/* The plain-C closed loop; see twr_loop.h. The sample is twr_sample.c's; the controller's
 * side here is the generated estimator and laws themselves, as the Python engines run
 * them (the controller library, twr_sim.c, adds a firmware's checks). Every order, width
 * and default is the generated layout's (twr_layout.h). */
#include "twr_loop.h"

#include <stddef.h>
#include <string.h>

#include "twr_calls.h"

static const twr_lumped_pair PITCH_LAWS[TWR_N_CONTROLLERS] = TWR_PITCH_LAW_TABLE;
static const twr_lumped_pair YAW_LAWS[TWR_N_CONTROLLERS] = TWR_YAW_LAW_TABLE;
static const twr_estimator_pair ESTIMATORS[TWR_N_ESTIMATORS - 1] = TWR_ESTIMATOR_TABLE;

/* The generated estimator (NULL without one) and laws with the k of this run. */
typedef struct {
  const twr_loop_settings *settings;
  const twr_estimator_pair *estimator;
  const twr_lumped_pair *pitch, *yaw;
  casadi_real k_pitch[TWR_MAX_LUMPED], k_yaw[TWR_MAX_LUMPED];
  casadi_real z[TWR_MAX_ESTIMATOR_STATE];
} generated_controller;

static int start(void *self, const casadi_real *y) {
  generated_controller *c = self;
  const twr_loop_settings *st = c->settings;
  return twr_call_init(c->estimator, y, st->estimator_p, st->estimator_constants, c->z)
             ? TWR_FUNCTION_FAILED
             : 0;
}

static int step(void *self, const casadi_real *seen, const casadi_real *held,
                const casadi_real *yd, const casadi_real *phid, casadi_real *v,
                casadi_real *x_hat) {
  generated_controller *c = self;
  const twr_loop_settings *st = c->settings;
  const casadi_real *x = seen;
  casadi_real u[TWR_N_LAW_OUTPUTS];
  int clipped = 0;
  if (c->estimator) {
    if (twr_call_step(c->estimator, c->z, seen, held, st->estimator_p, st->estimator_constants,
                      x_hat))
      return TWR_FUNCTION_FAILED;
    x = x_hat;
  }
  return twr_call_laws(c->pitch, c->k_pitch, c->yaw, c->k_yaw, x, yd, phid, st->v_max, u, v,
                       &clipped)
             ? TWR_FUNCTION_FAILED
             : 0;
}

/* The controller of the settings, or TWR_INVALID_SETTINGS / TWR_FUNCTION_FAILED. */
static int prepare(const twr_loop_settings *st, generated_controller *c,
                   twr_sample_controller *side) {
  if (!st || st->controller < 0 || st->controller >= TWR_N_CONTROLLERS || st->estimator < 0 ||
      st->estimator >= TWR_N_ESTIMATORS || !st->pitch_gains || !st->yaw_gains)
    return TWR_INVALID_SETTINGS;
  c->settings = st;
  c->estimator = NULL;
  if (st->estimator != TWR_ESTIMATOR_NONE) {
    c->estimator = &ESTIMATORS[st->estimator - 1];
    if (!c->estimator->step || !st->estimator_p || !st->estimator_constants ||
        c->estimator->step_sparsity_in(TWR_ARG_STEP_Z)[0] > TWR_MAX_ESTIMATOR_STATE)
      return TWR_INVALID_SETTINGS;
  }
  c->pitch = &PITCH_LAWS[st->controller];
  c->yaw = &YAW_LAWS[st->controller];
  if (twr_call_lumped(c->pitch, st->pitch_gains, c->k_pitch) ||
      twr_call_lumped(c->yaw, st->yaw_gains, c->k_yaw))
    return TWR_FUNCTION_FAILED;
  side->reads_sensors = c->estimator != NULL;
  side->start = start;
  side->step = step;
  side->self = c;
  return 0;
}

long twr_loop_run(const twr_loop_settings *st, long n, const casadi_real *x0,
                  const casadi_real *yd, const casadi_real *phid, const casadi_real *noise,
                  casadi_real *states, casadi_real *voltages, casadi_real *estimates,
                  int *fell) {
  generated_controller c;
  twr_sample_controller side;
  twr_sample_record out;
  int status = prepare(st, &c, &side);
  *fell = 0;
  if (status) return status;
  out = twr_sample_trajectory(states, voltages);
  out.estimates = estimates;
  return twr_sample_run(st, &side, n, x0, yd, phid, noise, &out, fell);
}

int twr_loop_batch(const twr_loop_settings *st, long runs, long n, const casadi_real *x0,
                   const casadi_real *p, const casadi_real *yd, const casadi_real *phid,
                   const casadi_real *noise, casadi_real *final_states, long *done,
                   int *fell) {
  twr_loop_settings one = *st;
  generated_controller c;
  twr_sample_controller side;
  twr_sample_record out;
  casadi_real v[TWR_N_INPUTS];
  long r;
  int status = prepare(&one, &c, &side);
  if (status) return status;
  memset(&out, 0, sizeof out);
  out.voltages = v; /* strides 0: only the last state and voltages are kept */
  for (r = 0; r < runs; ++r) {
    one.p = p + TWR_N_PARAMETERS * r;
    out.states = final_states + TWR_N_LOOP_STATE * r;
    done[r] = twr_sample_run(&one, &side, n, x0 + TWR_N_STATE * r, yd, phid,
                             noise ? noise + TWR_N_NOISE * (n + 1) * r : NULL, &out, fell + r);
    if (done[r] < 0) return (int)done[r];
  }
  return 0;
}
