/* The firmware example's board, simulated: its board_* functions on the generated
 * robot (twr_robot of twr_loop.c: the exact plant, ideal sensors, encoders in whole
 * counts), held still at a tilt of BOARD_TILT rad for the controller's start (its
 * TWR_INITIAL_SAMPLES reads), then released and run for BOARD_SAMPLES ticks; the
 * serial line is standard output (on the emulated target, semihosting). Included by twr_firmware_example.c with
 * -DBOARD='"simulated_board.h"'. */
#include <math.h>
#include <string.h>

#include "bits.h"
#include "twr_defaults.h"
#include "twr_sample.h"

#ifndef BOARD_TILT
#define BOARD_TILT 0.2
#endif
#ifndef BOARD_SAMPLES
#define BOARD_SAMPLES 3000
#endif

static twr_robot board;
static casadi_real board_state[TWR_N_LOOP_STATE], board_v[TWR_N_INPUTS];
static long board_ticks, board_reads; /* held still for the controller's start's reads */

static void board_init(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real mount[TWR_N_MOUNT] = TWR_SENSOR_MOUNT;
  twr_loop_settings settings;
  memset(&settings, 0, sizeof settings);
  settings.plant = TWR_PLANT_EXACT;
  settings.sample_period = TWR_SAMPLE_PERIOD;
  settings.substeps = TWR_DEFAULT_SUBSTEPS;
  settings.v_max = TWR_V_MAX; /* an ideal driver on the robot's supply */
  settings.p = p;
  settings.encoder_counts = ENCODER_COUNTS;
  settings.mount = mount;
  if (twr_robot_init(&board, &settings) != 0) put("board: the robot's settings are refused\n");
  board_state[TWR_X_PSI] = (casadi_real)BOARD_TILT;
}

static long board_count(casadi_real angle) {
  return (long)TWR_MATH(floor)(angle / (TWR_TWO_PI / ENCODER_COUNTS) + (casadi_real)0.5);
}

static void board_read(twr_measurement *m) {
  casadi_real y[TWR_N_MEASUREMENTS];
  /* NULL: held still (the accelerometer reads gravity alone) */
  const casadi_real *v = board_reads++ < TWR_INITIAL_SAMPLES ? NULL : board_v;
  if (!board.dt) board_init();
  twr_robot_read(&board, board_state, v, NULL, y);
  m->enc_l = board_count(y[TWR_Y_ENC_L]);
  m->enc_r = board_count(y[TWR_Y_ENC_R]);
  m->gyro_y = y[TWR_Y_GYRO_Y];
  m->acc_x = y[TWR_Y_ACC_X];
  m->acc_z = y[TWR_Y_ACC_Z];
}

static casadi_real board_battery_voltage(void) { return (casadi_real)12.0; }

/* The duty cycles times the battery's voltage, held for one sample. */
static void board_drive(casadi_real left, casadi_real right) {
  board_v[TWR_INPUT_V_L] = left * board_battery_voltage();
  board_v[TWR_INPUT_V_R] = right * board_battery_voltage();
  twr_robot_advance(&board, board_v, board_state);
  ++board_ticks;
}

static void board_serial_write(const char *data, int length) {
  char text[TWR_LOG_ROW_MAX + 1024];
  if (length < 0 || length >= (int)sizeof text) return;
  memcpy(text, data, (size_t)length);
  text[length] = '\0';
  put(text);
}

static int board_running(void) { return board_ticks < BOARD_SAMPLES; }
