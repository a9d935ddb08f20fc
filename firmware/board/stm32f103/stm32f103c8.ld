/* STM32F103C8 (Blue Pill): 64 KB flash, 20 KB RAM.
 * The stack top is placed at 0x20002000 (8 KB) so the same image also boots in QEMU's
 * stm32vldiscovery (8 KB SRAM); the firmware keeps .data + .bss + stack well below that. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 64K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 20K
}

_estack = ORIGIN(RAM) + 8K;
_min_stack = 1536;

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : {
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : {
        _sdata = .;
        *(.data*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    .bss (NOLOAD) : {
        _sbss = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM
    PROVIDE(end = .);
    ASSERT(_ebss + _min_stack <= _estack, "RAM: .data + .bss + stack exceed the 8 KB stack top")
    ASSERT(_ebss - ORIGIN(RAM) + _min_stack <= 6K, "RAM budget: keep .data + .bss + stack < 6 KB")
}
