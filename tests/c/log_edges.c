/* twr_log.h at its edges: a buffer too small, values out of range, a source to escape,
 * times from whole microseconds. Prints one result per line. */
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "twr_log.h"

int main(void) {
  char out[TWR_LOG_ROW_MAX], header[2048];
  twr_log_record r;
  memset(&r, 0, sizeof r);
  r.k = 123456789;
  r.v[0] = (casadi_real)-1.2345675;
  r.v[1] = (casadi_real)7.9999996;
  r.m.enc_l = -2147483647L;
  r.m.enc_r = 42;
  r.m.gyro_y = (casadi_real)NAN;
  r.m.acc_x = (casadi_real)2e9;
  r.m.acc_z = (casadi_real)-0.0000004;
  printf("%d|%s", twr_log_row(out, sizeof out, (casadi_real)0.001, &r), out);
  printf("%d|%s|\n", twr_log_row(out, 20, (casadi_real)0.001, &r), out);
  r.k = 7;
  printf("%d|%s|\n", twr_log_row(out, sizeof out, (casadi_real)1 / 300, &r), out);
  printf("%d\n", twr_log_header(header, 100, (casadi_real)0.001, 360, 8, NULL, "x"));
  printf("%d\n", twr_log_header(header, sizeof header, (casadi_real)1 / 300, 360, 8, NULL, "x"));
  twr_log_header(header, sizeof header, (casadi_real)0.001, 360, 8, "{\"gyro_noise_density\": 1}",
                 "a \"b\" \\ c\n");
  printf("%s", strstr(header, "# sensors"));
  /* The widest row: every field at its longest. */
  r.k = ULONG_MAX;
  r.v[0] = r.v[1] = r.m.gyro_y = r.m.acc_x = r.m.acc_z = (casadi_real)-999999999.9999994;
  r.m.enc_l = r.m.enc_r = LONG_MIN;
  printf("%d<%d\n", twr_log_row(out, sizeof out, (casadi_real)0.001, &r), TWR_LOG_ROW_MAX);
  return 0;
}
