/* make c-demo: balance from an initial tilt with the generated backstepping (or LQR)
 * laws on the generated exact plant, in plain C; writes the trajectory as CSV.
 *
 *   twr_demo [psi0 [duration [lqr|backstepping]]] > trajectory.csv
 *
 * The CSV's first line, a comment starting with '#', names the robot the controllers
 * and the plant are for; read it with numpy.genfromtxt(path, delimiter=",",
 * names=True, skip_header=1) or pandas.read_csv(path, comment="#").
 *
 * The starting point of a firmware loop: replace the plant by the sensors and the
 * motor driver, keep the control call. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "twr_defaults.h"
#include "twr_loop.h"

enum { MAX_SAMPLES = 20000 };

static casadi_real yd[MAX_SAMPLES][TWR_N_PITCH_REFERENCE], phid[MAX_SAMPLES][TWR_N_YAW_REFERENCE];
static casadi_real states[MAX_SAMPLES + 1][TWR_N_LOOP_STATE];
static casadi_real voltages[MAX_SAMPLES][TWR_N_INPUTS];

static void usage(FILE *out) {
  fprintf(out,
          "usage: twr_demo [psi0 [duration [lqr|backstepping]]] > trajectory.csv\n"
          "  psi0      initial tilt [rad], |psi0| < %g (default 0.1)\n"
          "  duration  run length [s], at most %g s (default 3)\n"
          "  law       lqr or backstepping (default backstepping)\n"
          "Balances the generated exact plant of %s (%.19s) and writes t, the loop state\n"
          "and the voltages as CSV; exit status 0 upright, 1 fell, 2 bad arguments.\n",
          (double)TWR_FALL_ANGLE, MAX_SAMPLES * (double)TWR_DEFAULT_SAMPLE_PERIOD,
          TWR_PARAMETER_SOURCE, TWR_PARAMETER_HASH);
}

/* argv[i] as a finite number, or a message and 0. */
static int number(const char *text, const char *what, double *value) {
  char *end;
  errno = 0;
  *value = strtod(text, &end);
  if (end == text || *end != '\0' || errno == ERANGE || !isfinite(*value)) {
    fprintf(stderr, "twr_demo: %s must be a finite number, got '%s' (see --help)\n", what, text);
    return 0;
  }
  return 1;
}

int main(int argc, char **argv) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real lqr_pitch[TWR_N_PITCH_GAINS] = TWR_LQR_PITCH_K;
  static const casadi_real lqr_yaw[TWR_N_YAW_GAINS] = TWR_LQR_YAW_K;
  static const casadi_real bs_pitch[TWR_N_PITCH_GAINS] = TWR_BACKSTEPPING_PITCH_C;
  static const casadi_real bs_yaw[TWR_N_YAW_GAINS] = TWR_BACKSTEPPING_YAW_C;
  double psi0 = 0.1, duration = 3.0;
  int lqr = 0;
  casadi_real x0[TWR_N_STATE] = {0};
  twr_loop_settings settings;
  long n, done, k;
  int fell;

  if (argc > 1 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
    usage(stdout);
    return 0;
  }
  for (k = 1; k < argc; ++k) {
    if (strncmp(argv[k], "--", 2) == 0) {
      fprintf(stderr, "twr_demo: unknown option '%s' (see --help)\n", argv[k]);
      return 2;
    }
  }
  if (argc > 4) {
    fprintf(stderr, "twr_demo: at most 3 arguments, got %d (see --help)\n", argc - 1);
    return 2;
  }
  if (argc > 1 && !number(argv[1], "psi0", &psi0)) return 2;
  if (argc > 2 && !number(argv[2], "duration", &duration)) return 2;
  if (argc > 3) {
    lqr = strcmp(argv[3], "lqr") == 0;
    if (!lqr && strcmp(argv[3], "backstepping") != 0) {
      fprintf(stderr, "twr_demo: the law is lqr or backstepping, got '%s' (see --help)\n", argv[3]);
      return 2;
    }
  }
  if (!(fabs(psi0) < TWR_FALL_ANGLE)) {
    fprintf(stderr, "twr_demo: psi0 must lie in (-%g, %g) rad, got %g\n", (double)TWR_FALL_ANGLE,
            (double)TWR_FALL_ANGLE, psi0);
    return 2;
  }
  settings.plant = TWR_PLANT_EXACT;
  settings.controller = lqr ? TWR_LQR : TWR_BACKSTEPPING;
  settings.sample_period = TWR_DEFAULT_SAMPLE_PERIOD;
  settings.substeps = TWR_DEFAULT_SUBSTEPS;
  settings.v_max = TWR_DEFAULT_V_MAX;
  settings.p = p;
  settings.pitch_gains = lqr ? lqr_pitch : bs_pitch;
  settings.yaw_gains = lqr ? lqr_yaw : bs_yaw;
  settings.encoder_counts = 0;
  settings.delay = 0;
  settings.estimator = TWR_ESTIMATOR_NONE; /* the true state */
  settings.estimator_p = settings.estimator_constants = NULL;
  settings.mount = settings.sensor_bias = NULL;

  if (!(duration >= settings.sample_period && duration <= MAX_SAMPLES * settings.sample_period)) {
    fprintf(stderr, "twr_demo: duration must lie in [%g, %g] s, got %g\n",
            (double)settings.sample_period, MAX_SAMPLES * settings.sample_period, duration);
    return 2;
  }
  n = (long)(duration / settings.sample_period + 0.5);
  x0[TWR_X_PSI] = (casadi_real)psi0;
  memset(yd, 0, sizeof yd);
  memset(phid, 0, sizeof phid);
  done = twr_loop_run(&settings, n, x0, &yd[0][0], &phid[0][0], NULL, &states[0][0],
                      &voltages[0][0], NULL, &fell);
  if (done < 0) return 2;
  printf("# twr_demo: %s on the exact plant, controllers and plant for %s (%s), psi0 %g rad\n",
         lqr ? "lqr" : "backstepping", TWR_PARAMETER_SOURCE, TWR_PARAMETER_HASH, psi0);
  printf("t,%s,%s\n", TWR_LOOP_STATE_NAMES, TWR_INPUT_NAMES);
  for (k = 0; k <= done; ++k) {
    int i;
    printf("%.6f", (double)(k * settings.sample_period));
    for (i = 0; i < TWR_N_LOOP_STATE; ++i) printf(",%.17g", (double)states[k][i]);
    if (k < done) printf(",%.17g,%.17g\n", (double)voltages[k][0], (double)voltages[k][1]);
    else printf(",,\n");
  }
  if (fell) fprintf(stderr, "twr_demo: fell at t = %.3f s\n", (double)(done * settings.sample_period));
  return fell ? 1 : 0;
}
