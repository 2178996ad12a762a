#include "semihost.h"

enum {
  SYS_WRITE0 = 0x04,
  SYS_EXIT = 0x18,
  SYS_EXIT_EXTENDED = 0x20,
  ADP_STOPPED_APPLICATION_EXIT = 0x20026
};

static int semihost(int op, const void *arg) {
  register int r0 __asm__("r0") = op;
  register const void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

void sh_write0(const char *text) { semihost(SYS_WRITE0, text); }

void sh_exit(int status) {
  /* SYS_EXIT_EXTENDED takes {reason, subcode}; QEMU exits with subcode. */
  static volatile int block[2];
  block[0] = ADP_STOPPED_APPLICATION_EXIT;
  block[1] = status;
  semihost(SYS_EXIT_EXTENDED, (const void *)block);
  /* Not reached under QEMU; on a debugger without the extension, plain SYS_EXIT. */
  semihost(SYS_EXIT, (const void *)ADP_STOPPED_APPLICATION_EXIT);
  for (;;) {
  }
}
