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

#include "twr_controller.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The longest row twr_log_row writes, with its newline and terminating NUL. */
#define TWR_LOG_ROW_MAX 160

/* One sample of a log. */
typedef struct {
  long k;                      /* the sample: t_k = k h */
  casadi_real v[TWR_N_INPUTS]; /* the voltages applied after the readings [V] */
  twr_measurement m;           /* the readings at t_k */
} twr_log_record;

/* Writes the log's first lines into out (size bytes, NUL-terminated): the format, the
 * metadata (sample_period h [s], encoder_counts per revolution, v_max [V], the robot
 * and the sensors of twr_defaults.h, and `source`: free text saying what ran) and the
 * columns. Returns the length, or -1 (out unchanged but for a NUL) if it does not fit. */
int twr_log_header(char *out, int size, casadi_real sample_period, long encoder_counts,
                   casadi_real v_max, const char *source);

/* Writes the row of record r (one line, with its newline) into out (size bytes,
 * NUL-terminated; TWR_LOG_ROW_MAX always suffice). Returns the length, or -1. A value
 * that is not finite or beyond 1e9 is written as nan or inf, which the reader refuses. */
int twr_log_row(char *out, int size, casadi_real sample_period, const twr_log_record *r);

#ifdef __cplusplus
}
#endif

#endif /* TWR_LOG_H */
