/* make c-demo: balance from an initial tilt with the controller library (the firmware's
 * calls: twr_controller.h) on the generated exact plant and sensors, in plain C; writes
 * the trajectory as CSV.
 *
 *   twr_demo [--write-log run.csv]
 *            [psi0 [duration [lqr|backstepping [kalman|complementary|ekf|none]]]]
 *
 * --write-log also writes the robot's log (twr_log.h: what it read and was driven
 * with), which `twr-symbolic identify` fits.
 *
 * The controller reads the simulated encoders (in counts), gyro and accelerometer
 * (ideal: no bias, no noise) through its estimator; with `none` it acts on the state
 * the encoders measure (its wheel angles quantized). The CSV's first line, a comment starting with '#', names the robot the
 * controllers and the plant are for; read it with numpy.genfromtxt(path,
 * delimiter=",", names=True, skip_header=1) or pandas.read_csv(path, comment="#").
 *
 * The starting point of a firmware loop: the calls of twr_sim.c are the firmware's,
 * with the plant in place of the sensors and the motor driver. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "twr_defaults.h"
#include "twr_sim.h"

enum { MAX_SAMPLES = 20000 };

static casadi_real yd[MAX_SAMPLES][TWR_N_PITCH_REFERENCE], phid[MAX_SAMPLES][TWR_N_YAW_REFERENCE];
static casadi_real states[MAX_SAMPLES + 1][TWR_N_LOOP_STATE];
static casadi_real voltages[MAX_SAMPLES][TWR_N_INPUTS];
static int statuses[MAX_SAMPLES];
static twr_log_record records[MAX_SAMPLES];
static const char *const CONTROLLERS[TWR_N_CONTROLLERS] = TWR_CONTROLLER_NAMES;
static const char *const ESTIMATORS[TWR_N_ESTIMATORS] = TWR_ESTIMATOR_NAMES;

static void usage(FILE *out) {
  fprintf(out,
          "usage: twr_demo [--write-log run.csv] [psi0 [duration [law [estimator]]]] "
          "> trajectory.csv\n"
          "  --write-log  also write the robot's log (readings and voltages) for identify\n"
          "  psi0       initial tilt [rad], |psi0| < %g (default 0.1)\n"
          "  duration   run length [s], at most %g s (default 3)\n"
          "  law        lqr or backstepping (default backstepping)\n"
          "  estimator  kalman, complementary, ekf or none (the measured state; default kalman)\n"
          "Balances the generated exact plant of %s (%.19s) with the controller library\n"
          "and writes t, the loop state, the voltages and the controller's status as CSV;\n"
          "exit status 0 upright, 1 fell, 2 bad arguments.\n",
          (double)TWR_FALL_ANGLE, MAX_SAMPLES * (double)TWR_SAMPLE_PERIOD,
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

/* The index of `text` among `names`, or -1. */
static int lookup(const char *text, const char *const *names, int count) {
  int i;
  for (i = 0; i < count; ++i)
    if (strcmp(text, names[i]) == 0) return i;
  return -1;
}

/* The robot's log of the run's `done` samples into `path` (written whole under a
 * temporary name, then renamed: nothing half-written under `path`); 1, or a message
 * and 0. */
static int write_log(const char *path, const twr_log_record *r, long done,
                     const twr_loop_settings *robot, const twr_controller_config *config,
                     const char *law, const char *estimator) {
  char line[2048], partial[4096], source[256];
  FILE *out;
  long k;
  int ok;
  if (strlen(path) + 9 > sizeof partial) {
    fprintf(stderr, "twr_demo: the log's name is too long\n");
    return 0;
  }
  snprintf(source, sizeof source, "twr_demo: exact plant, %s on the %s estimate, ideal sensors",
           law, estimator);
  snprintf(partial, sizeof partial, "%s.partial", path);
  if (!(out = fopen(partial, "w"))) {
    fprintf(stderr, "twr_demo: cannot write %s: %s\n", partial, strerror(errno));
    return 0;
  }
  /* The default sensors' noise in the metadata, though the demo's are ideal: the fit
   * weights each reading by it (the source says so). */
  ok = twr_log_header(line, sizeof line, robot->sample_period, config->encoder_counts,
                      config->v_max, NULL, source) > 0 &&
       fputs(line, out) >= 0;
  for (k = 0; ok && k < done; ++k)
    ok = twr_log_row(line, sizeof line, robot->sample_period, &r[k]) > 0 && fputs(line, out) >= 0;
  if (fclose(out) != 0) ok = 0;
  if (!ok || rename(partial, path) != 0) {
    fprintf(stderr, "twr_demo: cannot write the log %s: %s\n", path, strerror(errno));
    remove(partial);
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
#define CONSTANTS_(NAME, e) static const casadi_real NAME##_E[] = e;
  TWR_ESTIMATOR_DEFAULTS(CONSTANTS_)
#define POINTER_(NAME, e) NAME##_E,
  const casadi_real *constants[TWR_N_ESTIMATORS] = {NULL, TWR_ESTIMATOR_DEFAULTS(POINTER_)};
  static const casadi_real mount[TWR_N_MOUNT] = TWR_SENSOR_MOUNT;
  static const casadi_real no_bias[TWR_N_SENSOR_BIAS] = {0};
  double psi0 = 0.1, duration = 3.0;
  int law = TWR_BACKSTEPPING, estimator = TWR_ESTIMATOR_KALMAN;
  casadi_real x0[TWR_N_STATE] = {0};
  twr_loop_settings robot;
  twr_controller_config config;
  long n, done, k;
  int fell;

  const char *log_path = NULL, *args[4];
  int n_args = 0;
  if (argc > 1 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
    usage(stdout);
    return 0;
  }
  for (k = 1; k < argc; ++k) {
    if (strcmp(argv[k], "--write-log") == 0) {
      if (k + 1 >= argc || log_path) {
        fprintf(stderr, "twr_demo: --write-log needs one file name (see --help)\n");
        return 2;
      }
      log_path = argv[++k];
    } else if (strncmp(argv[k], "--", 2) == 0) {
      fprintf(stderr, "twr_demo: unknown option '%s' (see --help)\n", argv[k]);
      return 2;
    } else if (n_args == 4) {
      fprintf(stderr, "twr_demo: at most 4 arguments besides --write-log (see --help)\n");
      return 2;
    } else {
      args[n_args++] = argv[k];
    }
  }
  if (n_args > 0 && !number(args[0], "psi0", &psi0)) return 2;
  if (n_args > 1 && !number(args[1], "duration", &duration)) return 2;
  if (n_args > 2 && (law = lookup(args[2], CONTROLLERS, TWR_N_CONTROLLERS)) < 0) {
    fprintf(stderr, "twr_demo: the law is lqr or backstepping, got '%s' (see --help)\n", args[2]);
    return 2;
  }
  if (n_args > 3 && (estimator = lookup(args[3], ESTIMATORS, TWR_N_ESTIMATORS)) < 0) {
    fprintf(stderr,
            "twr_demo: the estimator is kalman, complementary, ekf or none, got '%s' (see --help)\n",
            args[3]);
    return 2;
  }
  if (log_path && estimator == TWR_ESTIMATOR_NONE) {
    fprintf(stderr, "twr_demo: --write-log needs an estimator: on the measured state no IMU is "
                    "read\n");
    return 2;
  }
  if (!(fabs(psi0) < TWR_FALL_ANGLE)) {
    fprintf(stderr, "twr_demo: psi0 must lie in (-%g, %g) rad, got %g\n", (double)TWR_FALL_ANGLE,
            (double)TWR_FALL_ANGLE, psi0);
    return 2;
  }
  memset(&robot, 0, sizeof robot);
  robot.plant = TWR_PLANT_EXACT;
  robot.sample_period = TWR_SAMPLE_PERIOD;
  robot.substeps = TWR_DEFAULT_SUBSTEPS;
  robot.v_max = TWR_V_MAX;
  robot.pwm_steps = TWR_PWM_STEPS; /* the robot's motor driver */
  robot.deadband = TWR_DEADBAND;
  robot.internal_resistance = TWR_INTERNAL_RESISTANCE;
  robot.p = p;
  robot.encoder_counts = TWR_ENCODER_COUNTS;
  robot.mount = mount;
  robot.sensor_bias = no_bias;
  config.controller = law;
  config.estimator = estimator;
  config.p = p;
  config.pitch_gains = law == TWR_LQR ? lqr_pitch : bs_pitch;
  config.yaw_gains = law == TWR_LQR ? lqr_yaw : bs_yaw;
  config.estimator_constants = constants[estimator];
  config.sample_period = robot.sample_period;
  config.encoder_counts = robot.encoder_counts;
  config.v_max = TWR_V_MAX;
  config.deadband = TWR_DEADBAND;

  if (!(duration >= robot.sample_period && duration <= MAX_SAMPLES * robot.sample_period)) {
    fprintf(stderr, "twr_demo: duration must lie in [%g, %g] s, got %g\n",
            (double)robot.sample_period, MAX_SAMPLES * robot.sample_period, duration);
    return 2;
  }
  n = (long)(duration / robot.sample_period + 0.5);
  x0[TWR_X_PSI] = (casadi_real)psi0;
  memset(yd, 0, sizeof yd);
  memset(phid, 0, sizeof phid);
  done = twr_sim_run(&robot, &config, n, x0, *yd, *phid, NULL, *states, *voltages, statuses,
                     log_path ? records : NULL, &fell);
  if (done < 0) {
    fprintf(stderr, "twr_demo: the simulation failed (status %ld)\n", done);
    return 2;
  }
  if (log_path && !write_log(log_path, records, done, &robot, &config, CONTROLLERS[law],
                             ESTIMATORS[estimator]))
    return 2;
  printf("# twr_demo: %s on the %s%s, exact plant, controllers and plant for %s (%s), "
         "psi0 %g rad\n",
         CONTROLLERS[law], estimator == TWR_ESTIMATOR_NONE ? "measured state" : ESTIMATORS[estimator],
         estimator == TWR_ESTIMATOR_NONE ? "" : " estimate", TWR_PARAMETER_SOURCE,
         TWR_PARAMETER_HASH, psi0);
  printf("t,%s,%s,status\n", TWR_LOOP_STATE_NAMES, TWR_INPUT_NAMES);
  for (k = 0; k <= done; ++k) {
    int i;
    printf("%.6f", (double)(k * robot.sample_period));
    for (i = 0; i < TWR_N_LOOP_STATE; ++i) printf(",%.17g", (double)states[k][i]);
    if (k < done)
      printf(",%.17g,%.17g,%d\n", (double)voltages[k][TWR_INPUT_V_L],
             (double)voltages[k][TWR_INPUT_V_R], statuses[k]);
    else
      printf(",,,\n");
  }
  if (fell) fprintf(stderr, "twr_demo: fell at t = %.3f s\n", (double)(done * robot.sample_period));
  return fell ? 1 : 0;
}
