/* A robot's log in the toolkit's format, for `twr-symbolic identify`: the readings the
 * controller was given and the voltages it applied, one CSV row per sample, after a
 * header of metadata. Written without printf or the heap, so that a firmware can send
 * it over a serial line: format rows from a queue of twr_log_record outside the
 * control interrupt.
 *
 * Row k: t_k = k h [s], the voltages applied over [t_k, t_k + h) [V], the encoder counts
 * and the IMU read at t_k (before those voltages), in the units of twr_measurement;
 * numbers with 6 decimals (the encoders whole). The fixed metadata (the robot the
 * controller ran with, the sensors' noise and mount) come from twr_defaults.h. */
#ifndef TWR_LOG_H
#define TWR_LOG_H

#include <stddef.h> /* NULL, for the default sensors */

#include "twr_controller.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The longest row twr_log_row writes, with its newline and terminating NUL (159 + 1
 * with an 8-byte long). */
#define TWR_LOG_ROW_MAX 160

/* One sample of a log. */
typedef struct {
  unsigned long k;             /* the sample: t_k = k h */
  casadi_real v[TWR_N_INPUTS]; /* the voltages applied after the readings [V] */
  twr_measurement m;           /* the readings at t_k */
} twr_log_record;

/* Writes the log's first lines into out (size bytes, NUL-terminated): the format, the
 * metadata (sample_period h [s], encoder_counts per revolution, v_max [V], the robot of
 * twr_defaults.h, the sensors, and `source`: free text saying what ran) and the
 * columns. `sensors` is your IMU's settings as a JSON object (the keys of
 * twr_symbolic.sensor_settings.SensorSettings but encoder_counts: noise densities, the
 * mount in metres), or NULL for twr_defaults.h's, the toolkit's default sensors.
 * Returns the length, or -1 (out holds an empty string) if it does not fit or if h does
 * not divide a second into whole microseconds (1 ms, 2 ms, 0.5 ms do; 1/300 s does not:
 * the log's times have 6 decimals). */
int twr_log_header(char *out, int size, casadi_real sample_period, long encoder_counts,
                   casadi_real v_max, const char *sensors, const char *source);

/* Writes the row of record r (one line, with its newline) into out (size bytes,
 * NUL-terminated; TWR_LOG_ROW_MAX always suffice). Returns the length, or -1 (as for
 * the header's period). A value that is not finite or beyond 1e9 is written as nan or
 * inf, which the reader refuses. */
int twr_log_row(char *out, int size, casadi_real sample_period, const twr_log_record *r);

#ifdef __cplusplus
}
#endif

#endif /* TWR_LOG_H */
