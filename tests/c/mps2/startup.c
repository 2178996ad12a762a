/* Minimal Cortex-M4F start-up for the QEMU test images: vector table, FPU on,
 * .data copied, .bss cleared, main(), then semihosting exit with main's status.
 * Any fault prints a line and exits with status 3, so a crash never hangs a test. */
#include <stdint.h>

#include "semihost.h"

extern uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[], _stack_top[];
int main(void);

void Reset_Handler(void) __attribute__((noreturn));
void Fault_Handler(void) __attribute__((noreturn));

typedef void (*handler)(void);
typedef struct {
  uint32_t *initial_sp;
  handler vectors[15];
} vector_table;

__attribute__((section(".vectors"), used)) const vector_table twr_vector_table = {
    _stack_top,
    {Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
     Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler,
     Fault_Handler}};

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

void Reset_Handler(void) {
  uint32_t *src, *dst;
  /* CP10 and CP11 full access: without it the first VFP instruction faults
   * (UsageFault NOCP, escalated to HardFault). */
  SCB_CPACR |= 0xFu << 20;
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  for (src = _sidata, dst = _sdata; dst < _edata;) *dst++ = *src++;
  for (dst = _sbss; dst < _ebss;) *dst++ = 0;
  sh_exit(main());
}

void Fault_Handler(void) {
  sh_write0("FAULT: an exception other than reset was taken\n");
  sh_exit(3);
}
