/* QEMU mps2-an386 (Cortex-M4F, AN386 = AN385 memory map, hw/arm/mps2.c):
 *   0x00000000  4 MiB ZBT SSRAM1  -> "FLASH" (vectors, code, constants; QEMU loads the ELF here)
 *   0x20000000  4 MiB ZBT SSRAM2/3 -> "RAM" (data, bss, stack)
 * A real Cortex-M4F part has far less of each; the sizes the report quotes come
 * from the objects, not from these regions. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = 16K;

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  _sidata = LOADADDR(.data);
  .data : ALIGN(4)
  {
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH

  .bss (NOLOAD) : ALIGN(4)
  {
    _sbss = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM

  .stack (NOLOAD) : ALIGN(8)
  {
    _stack_bottom = .;
    . += STACK_SIZE;
    _stack_top = .;
  } > RAM

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
