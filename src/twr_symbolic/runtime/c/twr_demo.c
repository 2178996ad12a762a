/* make c-demo: balance from an initial tilt with the generated backstepping (or LQR)
 * laws on the generated exact plant, in plain C; writes the trajectory as CSV.
 *
 *   twr_demo [psi0 [duration [lqr|backstepping]]] > trajectory.csv
 *
 * The starting point of a firmware loop: replace the plant by the sensors and the
 * motor driver, keep the control call. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "twr_defaults.h"
#include "twr_loop.h"

enum { MAX_SAMPLES = 20000 };

static casadi_real yd[MAX_SAMPLES][TWR_N_PITCH_REFERENCE], phid[MAX_SAMPLES][TWR_N_YAW_REFERENCE];
static casadi_real states[MAX_SAMPLES + 1][TWR_N_LOOP_STATE];
static casadi_real voltages[MAX_SAMPLES][TWR_N_INPUTS];

int main(int argc, char **argv) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real lqr_pitch[TWR_N_PITCH_GAINS] = TWR_LQR_PITCH_K;
  static const casadi_real lqr_yaw[TWR_N_YAW_GAINS] = TWR_LQR_YAW_K;
  static const casadi_real bs_pitch[TWR_N_PITCH_GAINS] = TWR_BACKSTEPPING_PITCH_C;
  static const casadi_real bs_yaw[TWR_N_YAW_GAINS] = TWR_BACKSTEPPING_YAW_C;
  casadi_real psi0 = argc > 1 ? atof(argv[1]) : 0.1;
  casadi_real duration = argc > 2 ? atof(argv[2]) : 3.0;
  int lqr = argc > 3 && strcmp(argv[3], "lqr") == 0;
  casadi_real x0[TWR_N_STATE] = {0};
  twr_loop_settings settings;
  long n, done, k;
  int fell;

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

  n = (long)(duration / settings.sample_period + 0.5);
  if (n < 1 || n > MAX_SAMPLES) {
    fprintf(stderr, "twr_demo: duration must give 1..%d samples\n", MAX_SAMPLES);
    return 2;
  }
  x0[TWR_X_PSI] = psi0;
  memset(yd, 0, sizeof yd);
  memset(phid, 0, sizeof phid);
  done = twr_loop_run(&settings, n, x0, &yd[0][0], &phid[0][0], NULL, &states[0][0],
                      &voltages[0][0], &fell);
  if (done < 0) return 2;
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
