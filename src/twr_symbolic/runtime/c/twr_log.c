/* A robot's log in the toolkit's format; see twr_log.h. */
#include "twr_log.h"

#include "twr_defaults.h"

/* A writer into a bounded buffer: once full it stays full and the result is -1. */
typedef struct {
  char *out;
  int size, length;
} sink;

static void put(sink *s, char ch) {
  if (s->length < 0) return;
  if (s->length + 1 >= s->size) {
    s->length = -1;
    return;
  }
  s->out[s->length++] = ch;
}

static void text(sink *s, const char *t) {
  while (*t) put(s, *t++);
}

static void whole(sink *s, unsigned long value) {
  char digits[3 * sizeof value]; /* more than the decimal digits of any unsigned long */
  int n = 0;
  do {
    digits[n++] = (char)('0' + value % 10);
    value /= 10;
  } while (value);
  while (n) put(s, digits[--n]);
}

static void integer(sink *s, long value) {
  if (value < 0) {
    put(s, '-');
    whole(s, 0ul - (unsigned long)value);
  } else {
    whole(s, (unsigned long)value);
  }
}

/* x with `decimals` (<= 9) decimals, rounded half away from zero. The fraction is
 * taken off in casadi_real (exact) and only it is scaled, so a float build keeps
 * every digit a float has. */
static void fixed(sink *s, casadi_real x, int decimals) {
  unsigned long scale = 1, integral, fraction;
  casadi_real magnitude = x < 0 ? -x : x;
  int i;
  if (x != x) {
    text(s, "nan");
    return;
  }
  if (x < 0) put(s, '-');
  if (!(magnitude < (casadi_real)1e9)) {
    text(s, "inf");
    return;
  }
  for (i = 0; i < decimals; ++i) scale *= 10;
  integral = (unsigned long)magnitude;
  fraction = (unsigned long)((magnitude - (casadi_real)integral) * (casadi_real)scale +
                             (casadi_real)0.5);
  if (fraction >= scale) {
    integral += 1;
    fraction -= scale;
  }
  whole(s, integral);
  if (!decimals) return;
  put(s, '.');
  for (scale /= 10; scale; scale /= 10) put(s, (char)('0' + fraction / scale % 10));
}

/* The samples in a second, when h divides a second into whole microseconds (the
 * times are then exact in 6 decimals); else 0. */
static long samples_per_second(casadi_real h) {
  long per_second = h > 0 ? (long)((casadi_real)1 / h + (casadi_real)0.5) : 0;
  casadi_real off = (casadi_real)per_second * h - (casadi_real)1;
  if (per_second < 1 || per_second > 1000000 || 1000000 % per_second ||
      off > (casadi_real)1e-6 || off < (casadi_real)-1e-6)
    return 0;
  return per_second;
}

/* t_k = k h with 6 decimals, from whole numbers (a float's k h would lose the last
 * digits after seconds). */
static void sample_time(sink *s, unsigned long k, long per_second) {
  unsigned long step = 1000000ul / (unsigned long)per_second;
  unsigned long micro = (k % (unsigned long)per_second) * step;
  whole(s, k / (unsigned long)per_second);
  put(s, '.');
  for (step = 100000; step; step /= 10) put(s, (char)('0' + micro / step % 10));
}

/* A JSON string: quotes, backslashes and control characters escaped. */
static void json_string(sink *s, const char *t) {
  static const char hex[] = "0123456789abcdef";
  put(s, '"');
  for (; *t; ++t) {
    unsigned char ch = (unsigned char)*t;
    if (ch == '"' || ch == '\\') {
      put(s, '\\');
      put(s, (char)ch);
    } else if (ch < 0x20) {
      text(s, "\\u00");
      put(s, hex[ch >> 4]);
      put(s, hex[ch & 15]);
    } else {
      put(s, (char)ch);
    }
  }
  put(s, '"');
}

static int finish(sink *s) {
  if (s->size > 0) s->out[s->length < 0 ? 0 : s->length] = '\0';
  return s->length;
}

int twr_log_header(char *out, int size, casadi_real sample_period, long encoder_counts,
                   casadi_real v_max, const char *sensors, const char *source) {
  sink s;
  s.out = out;
  s.size = size;
  s.length = out && size > 0 && samples_per_second(sample_period) ? 0 : -1;
  text(&s, TWR_LOG_FORMAT "\n# sample_period = ");
  fixed(&s, sample_period, 9);
  text(&s, "\n# encoder_counts = ");
  integer(&s, encoder_counts);
  text(&s, "\n# v_max = ");
  fixed(&s, v_max, 6);
  text(&s, "\n" TWR_LOG_PARAMETERS "\n# sensors = ");
  text(&s, sensors ? sensors : TWR_LOG_SENSORS);
  text(&s, "\n# source = ");
  json_string(&s, source ? source : "");
  text(&s, "\n" TWR_LOG_COLUMNS "\n");
  return finish(&s);
}

int twr_log_row(char *out, int size, casadi_real sample_period, const twr_log_record *r) {
  long per_second = samples_per_second(sample_period);
  sink s;
  s.out = out;
  s.size = size;
  s.length = out && size > 0 && r && per_second ? 0 : -1;
  if (s.length < 0) return finish(&s);
/* The columns in the generated order: the time first, each other after a comma. */
#define TIME_() sample_time(&s, r->k, per_second);
#define INPUT_(i) put(&s, ','), fixed(&s, r->v[i], 6);
#define COUNT_(field) put(&s, ','), integer(&s, r->m.field);
#define IMU_(field) put(&s, ','), fixed(&s, r->m.field, 6);
  TWR_LOG_ROW(TIME_, INPUT_, COUNT_, IMU_)
  put(&s, '\n');
  return finish(&s);
}
