/* Arm semihosting (BKPT 0xAB on M-profile), the three calls the test images need. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

void sh_write0(const char *text);       /* SYS_WRITE0: a NUL-terminated string to the host */
void sh_exit(int status) __attribute__((noreturn)); /* SYS_EXIT_EXTENDED: QEMU exits with status */

#endif
