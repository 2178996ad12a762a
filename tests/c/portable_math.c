/* See portable_math.h. The polynomials are Cephes' single-precision minimax ones (about
 * 1e-7 relative error over the ranges below), after a Cody-Waite reduction. */
#include "portable_math.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

static const float PI = 3.14159265f, HALF_PI = 1.57079633f, QUARTER_PI = 0.785398163f;

/* pi/2 in three parts with few bits each: j * P1 and j * P2 are exact for |j| < 2^10. */
static const float P1 = 1.5703125f, P2 = 4.837512969970703125e-4f, P3 = 7.54978995489188216e-8f;

static float sin_poly(float r) {
  float z = r * r;
  return r + r * z * (-1.6666654611e-1f + z * (8.3321608736e-3f + z * -1.9515295891e-4f));
}

static float cos_poly(float r) {
  float z = r * r;
  return 1.0f - 0.5f * z +
         z * z * (4.166664568298827e-2f + z * (-1.388731625493765e-3f + z * 2.443315711809948e-5f));
}

/* x - j pi/2 in [-pi/4, pi/4]; the quadrant j mod 4. */
static float reduce(float x, int *quadrant) {
  float t = x * 0.636619772f;
  int j = (int)(t >= 0.0f ? t + 0.5f : t - 0.5f);
  float fj = (float)j;
  *quadrant = j & 3;
  return ((x - fj * P1) - fj * P2) - fj * P3;
}

float twr_sinf(float x) {
  int q;
  float r = reduce(x, &q);
  return q == 0 ? sin_poly(r) : q == 1 ? cos_poly(r) : q == 2 ? -sin_poly(r) : -cos_poly(r);
}

float twr_cosf(float x) {
  int q;
  float r = reduce(x, &q);
  return q == 0 ? cos_poly(r) : q == 1 ? -sin_poly(r) : q == 2 ? -cos_poly(r) : sin_poly(r);
}

/* atan of x >= 0: reduced to |x| <= tan(pi/8). */
static float atan_positive(float x) {
  float base = 0.0f, z;
  if (x > 2.414213562f) {
    base = HALF_PI;
    x = -1.0f / x;
  } else if (x > 0.414213562f) {
    base = QUARTER_PI;
    x = (x - 1.0f) / (x + 1.0f);
  }
  z = x * x;
  return base + ((((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z -
                  3.33329491539e-1f) * z * x + x);
}

float twr_atan2f(float y, float x) {
  float a;
  if (x == 0.0f) return y > 0.0f ? HALF_PI : y < 0.0f ? -HALF_PI : 0.0f;
  a = atan_positive(twr_fabsf(y / x));
  if (x < 0.0f) a = PI - a;
  return y < 0.0f ? -a : a;
}

float twr_expf(float x) {
  float n, r, z, p;
  int32_t bits;
  if (x > 88.0f) return HUGE_VALF;
  if (x < -87.0f) return 0.0f;
  n = twr_floorf(1.44269504088896341f * x + 0.5f);
  r = (x - n * 0.693359375f) - n * -2.12194440e-4f;
  z = r * r;
  p = ((((1.9875691500e-4f * r + 1.3981999507e-3f) * r + 8.3334519073e-3f) * r +
        4.1665795894e-2f) * r + 1.6666665459e-1f) * r + 5.0000001201e-1f;
  p = p * z + r + 1.0f;
  bits = ((int32_t)n + 127) << 23; /* 2^n, n in [-126, 127] */
  memcpy(&r, &bits, sizeof r);
  return p * r;
}

/* Correctly rounded in every IEEE implementation (and a VSQRT on the Cortex-M4F). */
float twr_sqrtf(float x) { return sqrtf(x); }

/* Exact operations: any correct implementation gives these bits. */
float twr_floorf(float x) {
  float t;
  if (!(x > -8388608.0f && x < 8388608.0f)) return x; /* |x| >= 2^23 (or NaN): integral */
  t = (float)(long)x;
  if (t == x) return x; /* keeps the sign of -0 */
  return t > x ? t - 1.0f : t;
}

float twr_fabsf(float x) { return x <= 0.0f ? 0.0f - x : x; }
