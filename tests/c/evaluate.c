/* Evaluates generated functions on points read from stdin, for the precision tests
 * and the per-call benchmark (bench/bench_codegen.py).
 *
 * Input, one line per call: the function's index in functions.inc, then every input
 * value (all inputs concatenated). Output, one line per call: every output value.
 * `evaluate --time N`: each line is evaluated N times and the line printed is the
 * wall time per call in ns instead. Built with -Dcasadi_real=float for the
 * single-precision test. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "twr_generated.h"

typedef int (*eval_t)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef const casadi_int *(*sparsity_t)(casadi_int);
typedef casadi_int (*count_t)(void);

struct entry {
  eval_t eval;
  count_t n_in, n_out;
  sparsity_t sparsity_in, sparsity_out;
};

#define F(name) {name, name##_n_in, name##_n_out, name##_sparsity_in, name##_sparsity_out},
static const struct entry table[] = {
#include "functions.inc"
};
#undef F

enum { MAX_SLOTS = 8, MAX_VALUES = 64 };

static casadi_int rows(const casadi_int *sparsity) { return sparsity[0]; }

static double seconds(void) {
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

int main(int argc, char **argv) {
  static casadi_real in[MAX_SLOTS][MAX_VALUES], out[MAX_SLOTS][MAX_VALUES];
  const casadi_real *arg[MAX_SLOTS];
  casadi_real *res[MAX_SLOTS];
  long calls = argc == 3 && strcmp(argv[1], "--time") == 0 ? atol(argv[2]) : 0;
  int index;
  while (scanf("%d", &index) == 1) {
    const struct entry *f = &table[index];
    casadi_int i, k;
    for (i = 0; i < f->n_in(); ++i) {
      for (k = 0; k < rows(f->sparsity_in(i)); ++k) {
        double value;
        if (scanf("%lf", &value) != 1) return EXIT_FAILURE;
        in[i][k] = (casadi_real)value;
      }
      arg[i] = in[i];
    }
    for (i = 0; i < f->n_out(); ++i) res[i] = out[i];
    if (calls > 0) {
      double start = seconds();
      long c;
      for (c = 0; c < calls; ++c) f->eval(arg, res, NULL, NULL, 0);
      printf("%.3f\n", 1e9 * (seconds() - start) / (double)calls);
      continue;
    }
    if (f->eval(arg, res, NULL, NULL, 0) != 0) return EXIT_FAILURE;
    for (i = 0; i < f->n_out(); ++i)
      for (k = 0; k < rows(f->sparsity_out(i)); ++k) printf("%.17g ", (double)out[i][k]);
    printf("\n");
  }
  return EXIT_SUCCESS;
}
