/* A firmware's use of the controller library, as a template: start-up, the estimator's
 * start from readings at rest, and a 1 kHz timer interrupt that reads the sensors,
 * steps the controller and sets the motors' PWM. `make firmware` links it for the
 * Cortex-M4F to measure the flash a product image needs.
 *
 * With LOG=1 it also writes the robot's log (twr_log.h) to a serial line, for
 * `twr-symbolic identify`: the interrupt queues each sample's readings and voltages,
 * the main loop formats them (about 80 bytes a row: 80 kB/s at 1 kHz, a 1 Mbaud line).
 *
 * The board_* functions are the board's (stand-ins here, on volatile variables, so that
 * the example links): replace them with your drivers. The design comes from
 * twr_defaults.h, written by `make regenerate-model` for your robot. */
#include "twr_controller.h"
#include "twr_defaults.h"
#include "twr_log.h"

#ifndef ENCODER_COUNTS
#define ENCODER_COUNTS TWR_ENCODER_COUNTS /* counts per wheel revolution: the robot file's */
#endif
/* The estimator: KALMAN, COMPLEMENTARY or EKF (one the library links). */
#ifndef ESTIMATOR
#define ESTIMATOR KALMAN
#endif
/* 1: write the robot's log to the serial line. */
#ifndef LOG
#define LOG 0
#endif
/* 1: drive as a remote control says (a forward speed and a yaw rate, twr_drive_step);
 * 0: stand still. The stand-in remote gives REMOTE_SPEED [m/s] and REMOTE_YAW_RATE
 * [rad/s]: replace remote_read with your receiver's. */
#ifndef DRIVE
#define DRIVE 0
#endif
#ifndef REMOTE_SPEED
#define REMOTE_SPEED 0
#endif
#ifndef REMOTE_YAW_RATE
#define REMOTE_YAW_RATE 0
#endif
#define CONCATENATE_(a, b) a##b
#define CONCATENATE(a, b) CONCATENATE_(a, b)

/* --- the board ------------------------------------------------------------------ */
#ifdef BOARD
#include BOARD /* your board's board_* functions (the tests': a simulated robot) */
#else
/* Stand-ins. */
static volatile long encoder_left_register, encoder_right_register;
static volatile casadi_real imu_register[TWR_N_IMU];     /* gyro_y [rad/s], acc_x, acc_z [m/s^2] */
static volatile casadi_real duty_register[TWR_N_INPUTS];
static volatile casadi_real battery_register = (casadi_real)12.0;

/* Each wheel's encoder relative to the body [counts], and the IMU converted to SI
 * units in the body frame of twr_controller.h. */
static void board_read(twr_measurement *m) {
  m->enc_l = encoder_left_register;
  m->enc_r = encoder_right_register;
  m->gyro_y = imu_register[TWR_IMU_GYRO_Y];
  m->acc_x = imu_register[TWR_IMU_ACC_X];
  m->acc_z = imu_register[TWR_IMU_ACC_Z];
}

/* Signed duty cycles in [-1, 1] of the left and right H-bridges. */
static void board_drive(casadi_real left, casadi_real right) {
  duty_register[TWR_INPUT_V_L] = left;
  duty_register[TWR_INPUT_V_R] = right;
}

static casadi_real board_battery_voltage(void) { return battery_register; }

#if LOG
static volatile char serial_register;

/* Sends `length` bytes over the serial line; the bytes are the caller's only until it
 * returns (a UART's transmit: block, or copy into the DMA's buffer). */
static void board_serial_write(const char *data, int length) {
  int i;
  for (i = 0; i < length; ++i) serial_register = data[i];
}
#endif

/* Whether to go on (a firmware runs until powered off). */
static int board_running(void) { return 1; }
#endif

#if LOG
/* --- the log: a queue from the interrupt to the main loop ------------------------- */
enum { QUEUE = 32 }; /* samples the main loop may fall behind by (a power of 2) */
static twr_log_record queue[QUEUE];
static volatile unsigned long queued, sent; /* written by the interrupt, the main loop */

/* Keeps the compiler from moving the queue's accesses across the counters' (one core:
 * the interrupt and the main loop need no more). */
#if defined(__GNUC__)
#define QUEUE_BARRIER() __asm__ volatile("" ::: "memory")
#else
#define QUEUE_BARRIER() ((void)0)
#endif

static void log_sample(unsigned long k, const twr_measurement *m, const casadi_real *v) {
  twr_log_record *r;
  if (queued - sent >= QUEUE) return; /* the line is too slow: this sample is lost */
  r = &queue[queued % QUEUE];
  r->k = k;
  r->m = *m;
  r->v[TWR_INPUT_V_L] = v[TWR_INPUT_V_L];
  r->v[TWR_INPUT_V_R] = v[TWR_INPUT_V_R];
  QUEUE_BARRIER(); /* the record first: the main loop reads it once it sees the count */
  ++queued;
}

static void log_start(void) {
  char header[1024];
  /* NULL: the robot file's sensors (TWR_LOG_SENSORS); or give your IMU's as JSON here. */
  int length = twr_log_header(header, sizeof header, TWR_SAMPLE_PERIOD, ENCODER_COUNTS,
                              TWR_V_MAX, NULL, "twr_firmware_example");
  if (length > 0) board_serial_write(header, length);
}

/* Sends what the interrupt queued; called from the main loop. */
static void log_send(void) {
  char row[TWR_LOG_ROW_MAX];
  while (sent != queued) {
    int length;
    QUEUE_BARRIER(); /* read the record after the count that announced it */
    length = twr_log_row(row, sizeof row, TWR_SAMPLE_PERIOD, &queue[sent % QUEUE]);
    if (length > 0) board_serial_write(row, length);
    QUEUE_BARRIER(); /* done with the record before its slot is given back */
    ++sent;
  }
}
#endif

/* --- the controller ------------------------------------------------------------- */
static twr_controller controller; /* the library's memory: the application owns it */
#if DRIVE
static twr_drive drive; /* the references' state */

static void remote_read(casadi_real *speed, casadi_real *yaw_rate) {
  *speed = (casadi_real)REMOTE_SPEED;
  *yaw_rate = (casadi_real)REMOTE_YAW_RATE;
}
#endif

static int controller_init(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real pitch[TWR_N_PITCH_GAINS] = TWR_BACKSTEPPING_PITCH_C;
  static const casadi_real yaw[TWR_N_YAW_GAINS] = TWR_BACKSTEPPING_YAW_C;
  static const casadi_real e[] = CONCATENATE(CONCATENATE(TWR_, ESTIMATOR), _E);
  twr_controller_config config;
  config.controller = TWR_BACKSTEPPING;
  config.estimator = CONCATENATE(TWR_ESTIMATOR_, ESTIMATOR);
  config.p = p;
  config.pitch_gains = pitch;
  config.yaw_gains = yaw;
  config.estimator_constants = e;
  config.sample_period = TWR_SAMPLE_PERIOD;
  config.encoder_counts = ENCODER_COUNTS;
  config.v_max = TWR_V_MAX;
  config.deadband = TWR_DEADBAND; /* make up for the driver's (the robot file's [driver]) */
#if DRIVE
  {
    static const casadi_real settings[TWR_N_DRIVE_SETTINGS] = TWR_DRIVE_SETTINGS;
    if (twr_drive_init(&drive, settings) != TWR_OK) return TWR_BAD_CONFIG;
  }
#endif
  return twr_controller_init(&controller, &config);
}

/* The robot held upright and still: the mean of TWR_INITIAL_SAMPLES readings, one per
 * tick, gives the gyro's bias and the tilt; the wheels' angles are measured from the
 * counts at rest. (A real firmware waits for each tick.) */
static int controller_start(void) {
  casadi_real imu[TWR_N_IMU] = {0};
  twr_measurement m;
  int i;
  for (i = 0; i < TWR_INITIAL_SAMPLES; ++i) {
    board_read(&m);
    imu[TWR_IMU_GYRO_Y] += m.gyro_y;
    imu[TWR_IMU_ACC_X] += m.acc_x;
    imu[TWR_IMU_ACC_Z] += m.acc_z;
  }
  for (i = 0; i < TWR_N_IMU; ++i) imu[i] /= TWR_INITIAL_SAMPLES;
  return twr_controller_start(&controller, imu, m.enc_l, m.enc_r);
}

/* The timer interrupt, every TWR_SAMPLE_PERIOD s (the robot file's [timing]): the
 * voltages the library returns, over the battery's, are the duty cycles. Motors off on
 * any fault. */
void timer_interrupt(void) {
#if DRIVE
  casadi_real yd[TWR_N_PITCH_REFERENCE], phid[TWR_N_YAW_REFERENCE], speed, yaw_rate;
#else
  static const casadi_real yd[TWR_N_PITCH_REFERENCE] = {0}; /* stand still */
  static const casadi_real phid[TWR_N_YAW_REFERENCE] = {0};
#endif
  casadi_real v[TWR_N_INPUTS], battery = board_battery_voltage();
  twr_measurement m;
  int status;
  board_read(&m);
#if DRIVE
  remote_read(&speed, &yaw_rate);
  twr_drive_rebase(&drive, &controller); /* the wheel angles stay small, however far */
  status = twr_drive_step(&drive, speed, yaw_rate, yd, phid);
  if (status == TWR_OK) status = twr_controller_step(&controller, &m, yd, phid, v);
#else
  status = twr_controller_step(&controller, &m, yd, phid, v);
#endif
  if ((status == TWR_OK || status == TWR_SATURATED) && battery > 0) {
    board_drive(v[TWR_INPUT_V_L] / battery, v[TWR_INPUT_V_R] / battery);
  } else {
    v[TWR_INPUT_V_L] = v[TWR_INPUT_V_R] = 0; /* motors off on any fault */
    board_drive(0, 0);
  }
#if LOG
  {
    static unsigned long k; /* the sample */
    log_sample(k++, &m, v); /* the voltages applied */
  }
#endif
}

int main(void) {
  if (controller_init() != TWR_OK || controller_start() != TWR_OK) return 1;
#if LOG
  log_start();
#endif
  while (board_running()) { /* stands for: enable the timer, then sleep */
    timer_interrupt();
#if LOG
    log_send(); /* what the interrupt queued, between interrupts */
#endif
  }
  return 0;
}
