/*
 * stm32f411re.ld - memory layout of the STM32F411RE (512 KiB flash, 128 KiB SRAM).
 *
 * Flash sectors (RM0383 table 4): 0-3 are 16 KiB, 4 is 64 KiB, 5-7 are 128 KiB.
 *   sector 0     0x08000000  16 KiB  vector table + the port's own code
 *   sector 1     0x08004000  16 KiB  CONFIGURATION (flash_config.c), never linked into
 *   sectors 2-7  0x08008000 480 KiB  the rest of the image
 * A small sector keeps the erase short (0.5 s max), which stalls the core.
 * `make flash` writes the two parts as separate .bin segments (flash.sh) so that no tool
 * erases sector 1 (the stored configuration) between them; a single .elf/.hex may.
 *
 * The QEMU image uses the same layout (netduinoplus2: 1 MiB flash, 128 KiB SRAM).
 */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH_S0 (rx)  : ORIGIN = 0x08000000, LENGTH = 16K
    CONFIG   (r)   : ORIGIN = 0x08004000, LENGTH = 16K
    FLASH    (rx)  : ORIGIN = 0x08008000, LENGTH = 480K
    RAM      (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

_estack = ORIGIN(RAM) + LENGTH(RAM);
_min_stack = 8K;    /* main stack at the top of RAM; not part of the static RAM budget */

SECTIONS
{
    .isr_vector :
    {
        . = ALIGN(4);
        KEEP(*(.isr_vector))
        *stm32f411*.o(.text .text.* .rodata .rodata.*)   /* objects of this port */
        . = ALIGN(4);
    } > FLASH_S0

    .text :
    {
        . = ALIGN(4);
        *(.text .text.*)
        *(.rodata .rodata.*)
        *(.glue_7) *(.glue_7t) *(.eh_frame)
        KEEP(*(.init)) KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    _sidata = LOADADDR(.data);

    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    ASSERT(_ebss + _min_stack <= _estack, "static RAM leaves less than _min_stack for the stack")

    /DISCARD/ :
    {
        *(.ARM.attributes.discard)
    }
}
