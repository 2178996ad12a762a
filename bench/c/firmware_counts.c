/* The controller library's costs on the emulated Cortex-M4F, region by region: each
 * region runs between bench_begin() and bench_end(), two empty functions whose first
 * instructions the benchmark finds in QEMU's execution trace. The name of each region
 * is printed (by semihosting) before it runs, so the trace's regions can be named. */
#include <stddef.h>

#include "semihost.h"
#include "twr_controller.h"
#include "twr_defaults.h"

enum { SAMPLES = 8 };

__attribute__((noipa, used)) void bench_begin(void) {}
__attribute__((noipa, used)) void bench_end(void) {}

static const casadi_real P[TWR_N_PARAMETERS] = TWR_PARAMETERS;
static const casadi_real LQR_PITCH[TWR_N_PITCH_GAINS] = TWR_LQR_PITCH_K;
static const casadi_real LQR_YAW[TWR_N_YAW_GAINS] = TWR_LQR_YAW_K;
static const casadi_real BS_PITCH[TWR_N_PITCH_GAINS] = TWR_BACKSTEPPING_PITCH_C;
static const casadi_real BS_YAW[TWR_N_YAW_GAINS] = TWR_BACKSTEPPING_YAW_C;
#define CONSTANTS_(NAME, e) static const casadi_real NAME##_E[] = e;
TWR_ESTIMATOR_DEFAULTS(CONSTANTS_)

/* Sample k: a robot rocking by a few hundredths of a radian and rolling forward. */
static void sample(int k, casadi_real *x, twr_measurement *m) {
  static const casadi_real tilt[SAMPLES] = {0.02f, -0.01f, 0.03f, 0.0f, -0.025f, 0.015f, 0.005f,
                                            -0.02f};
  casadi_real psi = tilt[k];
  x[TWR_X_THETA] = (casadi_real)k * (casadi_real)0.01;
  x[TWR_X_PSI] = psi;
  x[TWR_X_THETA_DOT] = (casadi_real)0.5;
  x[TWR_X_PSI_DOT] = -psi;
  x[TWR_X_PHI] = (casadi_real)0.001 * (casadi_real)k;
  x[TWR_X_PHI_DOT] = (casadi_real)0.1;
  m->enc_l = k;
  m->enc_r = k + 1;
  m->gyro_y = -psi;
  m->acc_x = (casadi_real)-9.81 * psi;
  m->acc_z = (casadi_real)9.81;
}

static int configure(twr_controller *c, int controller, int estimator) {
#define POINTER_(NAME, e) NAME##_E,
  static const casadi_real *const e[TWR_N_ESTIMATORS] = {NULL, TWR_ESTIMATOR_DEFAULTS(POINTER_)};
  twr_controller_config config;
  static const casadi_real at_rest[3] = {0, 0, (casadi_real)9.81};
  config.controller = controller;
  config.estimator = estimator;
  config.p = P;
  config.pitch_gains = controller == TWR_LQR ? LQR_PITCH : BS_PITCH;
  config.yaw_gains = controller == TWR_LQR ? LQR_YAW : BS_YAW;
  config.estimator_constants = e[estimator];
  config.sample_period = TWR_SAMPLE_PERIOD;
  config.encoder_counts = TWR_ENCODER_COUNTS;
  config.v_max = TWR_V_MAX;
  config.deadband = 0;
  if (twr_controller_init(c, &config) != TWR_OK) return 0;
  return estimator == TWR_ESTIMATOR_NONE || twr_controller_start(c, at_rest, 0, 0) == TWR_OK;
}

/* The laws alone, as generated: the lumped pair's apply (k computed once) or the direct
 * function of the gains. */
static void laws(const twr_controller *c, int lumped, const casadi_real *x,
                 const casadi_real *yd, const casadi_real *phid, casadi_real *u) {
  const casadi_real *arg[3];
  casadi_real *res[1];
  int lqr = c->controller == TWR_LQR;
  const casadi_real *pitch_gains = lqr ? LQR_PITCH : BS_PITCH, *yaw_gains = lqr ? LQR_YAW : BS_YAW;
  bench_begin();
  arg[0] = x;
  arg[1] = yd;
  arg[2] = lumped ? c->k_pitch : pitch_gains;
  res[0] = &u[0];
  if (lumped)
    lqr ? twr_state_feedback_pitch_lumped(arg, res, 0, 0, 0)
        : twr_backstepping_pitch_lumped(arg, res, 0, 0, 0);
  else
    lqr ? twr_state_feedback_pitch(arg, res, 0, 0, 0) : twr_backstepping_pitch(arg, res, 0, 0, 0);
  arg[0] = x + TWR_N_PITCH_STATE;
  arg[1] = phid;
  arg[2] = lumped ? c->k_yaw : yaw_gains;
  res[0] = &u[1];
  if (lumped)
    lqr ? twr_state_feedback_yaw_lumped(arg, res, 0, 0, 0)
        : twr_backstepping_yaw_lumped(arg, res, 0, 0, 0);
  else
    lqr ? twr_state_feedback_yaw(arg, res, 0, 0, 0) : twr_backstepping_yaw(arg, res, 0, 0, 0);
  bench_end();
}

int main(void) {
  static const char *const controllers[TWR_N_CONTROLLERS] = TWR_CONTROLLER_NAMES;
  static const char *const estimators[TWR_N_ESTIMATORS] = TWR_ESTIMATOR_NAMES;
  static const casadi_real yd[TWR_N_PITCH_REFERENCE] = {0.1f, 0.2f, 0, 0, 0};
  static const casadi_real phid[TWR_N_YAW_REFERENCE] = {0.05f, 0.1f, 0};
  static twr_controller c;
  casadi_real x[TWR_N_STATE], v[TWR_N_INPUTS], u[2];
  twr_measurement m;
  int law, est, k, form;
  for (law = 0; law < TWR_N_CONTROLLERS; ++law) {
    for (form = 0; form < 2; ++form) {
      if (!configure(&c, law, TWR_ESTIMATOR_NONE)) return 3;
      for (k = 0; k < SAMPLES; ++k) {
        sample(k, x, &m);
        sh_write0(controllers[law]);
        sh_write0(form ? " laws lumped\n" : " laws direct\n");
        laws(&c, form, x, yd, phid, u);
      }
    }
    for (est = 0; est < TWR_N_ESTIMATORS; ++est) {
      if (!configure(&c, law, est)) return 4;
      for (k = 0; k < SAMPLES; ++k) {
        sample(k, x, &m);
        sh_write0(controllers[law]);
        sh_write0(" step ");
        sh_write0(estimators[est]);
        sh_write0("\n");
        bench_begin();
        if (est == TWR_ESTIMATOR_NONE)
          twr_controller_act(&c, x, yd, phid, v);
        else
          twr_controller_step(&c, &m, yd, phid, v);
        bench_end();
      }
    }
  }
  for (k = 0; k < SAMPLES; ++k) { /* the markers' own cost */
    sh_write0("empty\n");
    bench_begin();
    bench_end();
  }
  return 0;
}
