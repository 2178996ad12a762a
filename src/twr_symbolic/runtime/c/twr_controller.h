/* The controller library of twr-symbolic: what a robot's firmware calls once per sample.
 *
 * It reads what the robot measures (the two motor encoders in counts, the IMU's pitch
 * rate and specific force), estimates the state with a generated estimator, runs the
 * generated pitch and yaw laws on the estimate and returns the two motor voltages and
 * a status. Fixed memory chosen by the caller (a twr_controller record), no
 * allocation, no mutable globals, re-entrant, no stdio.
 *
 * Units and signs (the layout of twr_layout.h): gyro_y is the body's pitch rate about
 * the axle (positive tilting forward) [rad/s]; acc_x, acc_z the specific force along
 * the body's forward and up axes [m/s^2] (upright at rest: 0, +g); enc_l, enc_r each
 * wheel's angle relative to the body in counts, encoder_counts per revolution,
 * positive rolling forward. The voltages are [v_l, v_r] in volts, within +-v_max: a
 * PWM duty of v / V_battery on an H-bridge, its sign the direction.
 *
 * From a timer interrupt every TWR_SAMPLE_PERIOD seconds (the robot file's [timing];
 * the library refuses another period): twr_controller_init once at start-up,
 * twr_controller_start with the mean of the readings over a short time at rest (the
 * gyro's bias and the tilt), then twr_controller_step at every tick, reading the
 * sensors just before (the voltages of the previous step still applied). */
#ifndef TWR_CONTROLLER_H
#define TWR_CONTROLLER_H

#include "twr_generated.h"
#include "twr_layout.h"

#ifdef __cplusplus
extern "C" {
#endif

/* What twr_controller_step returns. */
enum {
  TWR_OK = 0,              /* voltages within the limit */
  TWR_SATURATED = 1,       /* a voltage was clipped to +-v_max */
  TWR_FALLEN = 2,          /* the estimated tilt is past the fall angle: motors off */
  TWR_BAD_MEASUREMENT = 3, /* a reading is not finite or beyond the IMU's full scale
                              (TWR_GYRO_FULL_SCALE, TWR_ACCEL_FULL_SCALE): motors off */
  TWR_NOT_STARTED = 4,     /* twr_controller_start has not succeeded: motors off */
  TWR_BAD_CONFIG = -1,     /* twr_controller_init: the configuration is refused; then
                              twr_controller_act and _step return it, motors off */
  TWR_FAILED = -2,         /* a generated function failed */
  /* twr_controller_init: a configuration for other hardware than the design's (the robot
   * file's, in twr_defaults.h), refused like TWR_BAD_CONFIG: */
  TWR_BAD_PERIOD = -3,     /* sample_period is not TWR_SAMPLE_PERIOD, or not the period the
                              estimator's constants were designed for (their
                              slot TWR_E_SAMPLE_PERIOD) */
  TWR_BAD_SUPPLY = -4,     /* v_max is not TWR_V_MAX */
  TWR_BAD_ENCODERS = -5    /* encoder_counts is not TWR_ENCODER_COUNTS */
};

/* One sample's readings (twr_measurement) and the design (twr_controller_config) are
 * records of twr_layout.h: twr_controller_init copies the configuration, arrays too,
 * but the estimator's constants, which it reads where they are: keep them for the
 * controller's life (twr_defaults.h's, as a static const array, stay in flash). */

/* The controller's memory; its fields are the library's. */
typedef struct {
  int configured, controller, estimator, started;
  casadi_real p[TWR_N_PARAMETERS];
  const casadi_real *e; /* the estimator's constants, the caller's */
  casadi_real k_pitch[TWR_MAX_LUMPED], k_yaw[TWR_MAX_LUMPED];
  casadi_real z[TWR_MAX_ESTIMATOR_STATE];
  casadi_real x_hat[TWR_N_ESTIMATE];
  casadi_real v_before[TWR_N_INPUTS];
  long base_l, base_r; /* the whole turns the wheels' angles are measured from */
  long last_l, last_r;  /* the counts of the last step (what twr_controller_rebase moves) */
  casadi_real quantum, v_max, deadband;
} twr_controller;

/* Checks and copies the configuration (every number finite, and the hardware the
 * design is for: within 1e-6 of the design's period and supply, its encoders exactly;
 * the estimator's constants checked and kept by address), computes the laws'
 * coefficients once.
 * Returns TWR_OK, TWR_BAD_CONFIG (also for an estimator the image was built without,
 * -DTWR_LINK_<NAME>=0), TWR_BAD_PERIOD, TWR_BAD_SUPPLY, TWR_BAD_ENCODERS or TWR_FAILED. */
int twr_controller_init(twr_controller *c, const twr_controller_config *config);

/* Initialises the estimator from the mean of readings taken at rest: imu[TWR_N_IMU]
 * (TWR_IMU_* order: gyro_y, acc_x, acc_z) and the encoders' counts (at rest they do not
 * change). From then on each wheel's angle is its counts since the whole turn nearest
 * to these, taken in whole counts before any floating point (a long's difference, which
 * a counter that wraps as a long does keeps): a float build reads a counter at 10^8 as
 * one at the same place within a turn of 0. The estimate's theta and phi, and the
 * references, are from there. Returns TWR_OK, TWR_BAD_MEASUREMENT, TWR_FAILED, or
 * TWR_BAD_CONFIG without an estimator (or without an accepted configuration). */
int twr_controller_start(twr_controller *c, const casadi_real *imu, long enc_l, long enc_r);

/* One sample: the readings, the pitch references yd[TWR_N_PITCH_REFERENCE] and yaw
 * references phid[TWR_N_YAW_REFERENCE] -> v[TWR_N_INPUTS] and a status (TWR_OK,
 * TWR_SATURATED, or with v = 0: TWR_FALLEN, TWR_BAD_MEASUREMENT, TWR_NOT_STARTED,
 * TWR_FAILED). */
int twr_controller_step(twr_controller *c, const twr_measurement *m, const casadi_real *yd,
                        const casadi_real *phid, casadi_real *v);

/* The laws and the mixing alone, on a state x[TWR_N_STATE] (TWR_X_* order) the caller
 * has from elsewhere; what twr_controller_step does after its estimator. With the
 * configuration's deadband d (a duty), a nonzero voltage is moved out by d v_max (then
 * clipped to +-v_max), so that a driver that loses d of the duty applies what the laws
 * asked; the estimator is told the voltage the laws asked for. Returns
 * TWR_OK, TWR_SATURATED, or with v = 0: TWR_FALLEN, TWR_FAILED (also for a tilt that is
 * not a number), TWR_BAD_CONFIG (no configuration was accepted). */
int twr_controller_act(twr_controller *c, const casadi_real *x, const casadi_real *yd,
                       const casadi_real *phid, casadi_real *v);

/* The last estimate [x_hat, gyro bias] (TWR_N_ESTIMATE values). */
const casadi_real *twr_controller_estimate(const twr_controller *c);

/* Keeps the wheel angles small however far the robot drives: once their mean since the
 * origin is TWR_REBASE_TURNS whole turns or more, moves the origin by the k whole turns
 * nearest it, and the estimator's state with it (as its initialisation moves with the
 * encoders), so that a float build holds angles within a few turns after 10^8 counts as
 * after 10^3. Call it between samples, at most once each; then move the pitch
 * references' flat output back by k 2 pi R c_theta, as twr_drive_rebase does for the
 * driving commands' (the heading is not moved). Returns k (0: nothing moved, also before
 * a start). */
long twr_controller_rebase(twr_controller *c);

/* Driving commands: a remote control's forward speed [m/s] and yaw rate [rad/s] turned,
 * once per sample, into the references yd and phid that twr_controller_step takes
 * (each command followed at most at its acceleration, then smoothed, so that the
 * references' derivatives are continuous). The settings (TWR_DRIVE_* order, as
 * twr_defaults.h's TWR_DRIVE_SETTINGS gives them for the robot) are the accelerations
 * [m/s^2, rad/s^2], the smoothing's bandwidths [rad/s], the flat output's rise per metre
 * c_theta / R [rad/m] and the sample period [s]. */
typedef struct {
  casadi_real s[TWR_N_DRIVE_STATE]; /* the references' state: 0 at rest */
  casadi_real settings[TWR_N_DRIVE_SETTINGS];
} twr_drive;

/* Copies the settings (each finite, all but flat_per_metre > 0) and starts at rest, where
 * the robot is: TWR_OK or TWR_BAD_CONFIG. */
int twr_drive_init(twr_drive *d, const casadi_real *settings);

/* One sample: yd[TWR_N_PITCH_REFERENCE], phid[TWR_N_YAW_REFERENCE] for the commands;
 * TWR_OK, TWR_BAD_MEASUREMENT (a command not finite: the references stay), TWR_FAILED. */
int twr_drive_step(twr_drive *d, casadi_real speed, casadi_real yaw_rate, casadi_real *yd,
                   casadi_real *phid);

/* twr_controller_rebase(c), and the references moved with it: once a sample, before
 * twr_drive_step. Returns the whole turns moved. */
long twr_drive_rebase(twr_drive *d, twr_controller *c);

#ifdef __cplusplus
}
#endif

#endif /* TWR_CONTROLLER_H */
