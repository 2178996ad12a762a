/* Evaluates generated functions on points read from stdin, for the precision tests.
 *
 * Input, one line per call: the function's index in functions.inc, then every input
 * value (all inputs concatenated). Output, one line per call: every output value.
 * Built with -Dcasadi_real=float for the single-precision test. */
#include <stdio.h>
#include <stdlib.h>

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

int main(void) {
  static casadi_real in[MAX_SLOTS][MAX_VALUES], out[MAX_SLOTS][MAX_VALUES];
  const casadi_real *arg[MAX_SLOTS];
  casadi_real *res[MAX_SLOTS];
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
    if (f->eval(arg, res, NULL, NULL, 0) != 0) return EXIT_FAILURE;
    for (i = 0; i < f->n_out(); ++i)
      for (k = 0; k < rows(f->sparsity_out(i)); ++k) printf("%.17g ", (double)out[i][k]);
    printf("\n");
  }
  return EXIT_SUCCESS;
}
