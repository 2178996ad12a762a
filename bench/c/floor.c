/* The floor of the closed-loop benchmark: the exact plant and the linear
 * backstepping laws (zero references) written by hand, RK4 with the voltages held.
 *
 * State s = [theta, psi, theta_dot, psi_dot, phi, phi_dot, X, Y]; parameters p in
 * the order g, m, R, J_w, M, W, D, H, L, J_psi, J_phi, J_m, R_m, K_b, K_t, n, f_m, f_w.
 * Nothing is allocated; every parameter-only combination is computed once per run.
 * Built with bench/handwritten.py (the generated code's flags: -std=c99 -pedantic
 * -Wall -Wextra -Werror -O2). */
#include <math.h>

static const double FALL_ANGLE = 1.5707963267948966; /* pi / 2 */

/* Parameter-only combinations of the equations of motion M(q) q_ddot = f. */
typedef struct {
  double R;
  double two_jn2;   /* 2 J_m n^2, the motors' share of the pitch/wheel coupling */
  double mlr;       /* M L R */
  double ml2;       /* M L^2 */
  double mlg;       /* M L g */
  double a11, a22;  /* the constant diagonal of the 2x2 (theta, psi) block */
  double a11_a22;
  double m33;       /* the constant part of the yaw inertia */
  double kt;        /* K_t n / R_m: torque per volt */
  double beta2;     /* 2 (K_b K_t n / R_m + f_m): back-EMF and bearing damping, both motors */
  double fw2;       /* 2 f_w */
  double kw;        /* K_t n W / (2 R R_m): yaw torque per volt of v_r - v_l */
  double cy;        /* (K_b K_t n / R_m + f_m + f_w) W^2 / (2 R^2): yaw damping */
} plant;

static plant plant_constants(const double *p) {
  const double g = p[0], m = p[1], R = p[2], J_w = p[3], M = p[4], W = p[5], L = p[8];
  const double J_psi = p[9], J_phi = p[10], J_m = p[11], R_m = p[12], K_b = p[13];
  const double K_t = p[14], n = p[15], f_m = p[16], f_w = p[17];
  const double jn2 = J_m * (n * n), r2 = R * R, ml = M * L;
  /* One wheel's inertia seen at the axle, motor included: it enters M11 and M33. */
  const double wheel = jn2 + J_w + m * r2;
  const double half_ratio = 0.5 * W / R, w = half_ratio * W / R; /* W / 2R, W^2 / 2R^2 */
  const double kt = K_t * n / R_m, beta = K_b * kt + f_m;
  plant c;
  c.R = R;
  c.two_jn2 = 2 * jn2;
  c.mlr = ml * R;
  c.ml2 = ml * L;
  c.mlg = ml * g;
  c.a11 = 2 * wheel + M * r2;
  c.a22 = c.two_jn2 + J_psi + c.ml2;
  c.a11_a22 = c.a11 * c.a22;
  c.m33 = J_phi + w * wheel;
  c.kt = kt;
  c.beta2 = 2 * beta;
  c.fw2 = 2 * f_w;
  c.kw = c.kt * half_ratio;
  c.cy = (beta + f_w) * w;
  return c;
}

/* ds = d/dt s with the voltages v = [v_l, v_r] held. */
static void rate(const plant *c, const double *s, const double *v, double *ds) {
  const double td = s[2], pd = s[3], yd = s[5];
  const double sn = sin(s[1]), cs = cos(s[1]);
  const double a12 = c->mlr * cs - c->two_jn2;
  const double det = c->a11_a22 - a12 * a12;
  const double m33 = c->m33 + c->ml2 * sn * sn;
  const double ku = c->kt * (v[0] + v[1]);
  const double damping = c->beta2 * (pd - td);
  const double mlrs = c->mlr * sn, ml2sc = c->ml2 * sn * cs, yd2 = yd * yd;
  const double f1 = ku + mlrs * (yd2 + pd * pd) + damping - c->fw2 * td;
  const double f2 = ml2sc * yd2 + c->mlg * sn - damping - ku;
  const double f3 = c->kw * (v[1] - v[0]) - yd * (c->cy + 2 * ml2sc * pd + mlrs * td);
  const double speed = c->R * td;
  ds[0] = td;
  ds[1] = pd;
  ds[2] = (c->a22 * f1 - a12 * f2) / det; /* Cramer's rule on the 2x2 block */
  ds[3] = (c->a11 * f2 - a12 * f1) / det;
  ds[4] = yd;
  ds[5] = f3 / m33;
  ds[6] = speed * cos(s[4]);
  ds[7] = speed * sin(s[4]);
}

static void rk4_step(const plant *c, double dt, const double *v, double *s) {
  double k1[8], k2[8], k3[8], k4[8], tmp[8];
  const double half = dt / 2, sixth = dt / 6;
  int i;
  rate(c, s, v, k1);
  for (i = 0; i < 8; ++i) tmp[i] = s[i] + half * k1[i];
  rate(c, tmp, v, k2);
  for (i = 0; i < 8; ++i) tmp[i] = s[i] + half * k2[i];
  rate(c, tmp, v, k3);
  for (i = 0; i < 8; ++i) tmp[i] = s[i] + dt * k3[i];
  rate(c, tmp, v, k4);
  for (i = 0; i < 8; ++i) s[i] += sixth * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

static double clip(double v, double limit) {
  return v > limit ? limit : (v < -limit ? -limit : v);
}

/* n samples of period h from x0 (6), planar position from 0; the state after the last
 * sample (or the fall) into final_state (8). Returns the samples done, -1 on bad
 * arguments. */
long floor_run(const double *p, const double *pitch_gain, const double *yaw_gain,
               const double *x0, long n, double h, int substeps, double v_max,
               double *final_state, int *fell) {
  const plant c = plant_constants(p);
  double s[8], v[2];
  double dt;
  long k;
  int i;
  *fell = 0;
  if (n < 0 || substeps < 1) return -1;
  dt = h / substeps;
  for (i = 0; i < 6; ++i) s[i] = x0[i];
  s[6] = 0;
  s[7] = 0;
  for (k = 0; k < n; ++k) {
    const double u1 = pitch_gain[0] * s[0] + pitch_gain[1] * s[1] + pitch_gain[2] * s[2] +
                      pitch_gain[3] * s[3];
    const double u2 = yaw_gain[0] * s[4] + yaw_gain[1] * s[5];
    v[0] = clip((u1 - u2) / 2, v_max);
    v[1] = clip((u1 + u2) / 2, v_max);
    for (i = 0; i < substeps; ++i) rk4_step(&c, dt, v, s);
    if (!(fabs(s[1]) <= FALL_ANGLE)) {
      *fell = 1;
      break;
    }
  }
  for (i = 0; i < 8; ++i) final_state[i] = s[i];
  return *fell ? k + 1 : n;
}
