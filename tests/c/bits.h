/* Output for the test programs that run on the host and on the emulated Cortex-M4F
 * (QEMU mps2-an386, semihosting): text, and a value's bits in hexadecimal, so that two
 * builds can be compared bit for bit. */
#ifndef BITS_H
#define BITS_H

#include <string.h>

#include "twr_generated.h"

#if defined(__arm__)
#include "semihost.h"
static void put(const char *s) { sh_write0(s); }
#else
#include <stdio.h>
static void put(const char *s) { fputs(s, stdout); }
#endif

/* The bits of value, most significant byte first (little endian), and a space. */
static void put_bits(casadi_real value) {
  static const char digits[] = "0123456789abcdef";
  unsigned char bytes[sizeof value];
  char text[2 * sizeof value + 2];
  size_t i;
  memcpy(bytes, &value, sizeof value);
  for (i = 0; i < sizeof value; ++i) {
    text[2 * i] = digits[bytes[sizeof value - 1 - i] >> 4];
    text[2 * i + 1] = digits[bytes[sizeof value - 1 - i] & 15];
  }
  text[2 * sizeof value] = ' ';
  text[2 * sizeof value + 1] = '\0';
  put(text);
}

#endif
