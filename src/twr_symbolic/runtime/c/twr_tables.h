/* The generated functions as tables that the C runtime indexes by the layout's
 * enumerations: written once for the closed loop (twr_loop.c) and the controller
 * library (twr_controller.c). Internal to the runtime. */
#ifndef TWR_TABLES_H
#define TWR_TABLES_H

#include "twr_generated.h"
#include "twr_layout.h"

typedef int (*twr_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw,
                            casadi_real *w, int mem);

/* A generated pair: k = of_inputs(p or gains), once; then apply(..., k). */
typedef struct {
  twr_function of_inputs, apply;
  const casadi_int *(*k_sparsity)(casadi_int);
} twr_lumped_pair;

/* A generated estimator: z = init(y, p, e); (z, x_hat) = step(z, y, v, p, e).
 * All three are null for an estimator the image does not link (TWR_LINK_<NAME> = 0). */
typedef struct {
  twr_function init, step;
  const casadi_int *(*step_sparsity_in)(casadi_int);
} twr_estimator_pair;

#define TWR_PAIR_(of_inputs, apply) {of_inputs, apply, of_inputs##_sparsity_out},
#define TWR_ESTIMATOR_(NAME, init, step)                                                      \
  {TWR_LINK_##NAME ? init : 0, TWR_LINK_##NAME ? step : 0,                                    \
   TWR_LINK_##NAME ? step##_sparsity_in : 0},

/* Initializers: indexed by TWR_PLANT_*, by TWR_LQR / TWR_BACKSTEPPING, and by
 * TWR_ESTIMATOR_* - 1 (NONE has no functions). */
#define TWR_PLANT_TABLE {TWR_PLANT_PAIRS(TWR_PAIR_)}
#define TWR_PITCH_LAW_TABLE {TWR_PITCH_LAW_PAIRS(TWR_PAIR_)}
#define TWR_YAW_LAW_TABLE {TWR_YAW_LAW_PAIRS(TWR_PAIR_)}
#define TWR_ESTIMATOR_TABLE {TWR_ESTIMATOR_PAIRS(TWR_ESTIMATOR_)}

#endif /* TWR_TABLES_H */
