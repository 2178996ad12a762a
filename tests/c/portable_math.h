/* Single-precision math that gives the same bits on every IEEE-754 platform: plain
 * float arithmetic, no C library. The closed-loop test builds the float loop with
 *   -D'TWR_MATH(name)=twr_##name##f' -include portable_math.h
 * because glibc's and newlib's sinf and cosf differ by an ulp on many inputs, and one
 * ulp in a plant's sine is enough for the two closed loops to part. */
#ifndef PORTABLE_MATH_H
#define PORTABLE_MATH_H

float twr_sinf(float x);
float twr_cosf(float x);
float twr_atan2f(float y, float x);
float twr_expf(float x);
float twr_sqrtf(float x);
float twr_floorf(float x);
float twr_fabsf(float x);

#endif
