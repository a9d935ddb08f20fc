/* Cortex-M3 startup: vector table, .data copy, .bss clear, fault handling. */
#include <stdint.h>

#include "regs.h"

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
extern int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);
void board_fatal(void);

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) *dst++ = *src++;
    for (uint32_t *dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    main();
    board_fatal();
}

void Default_Handler(void) { board_fatal(); }

#define IRQ_COUNT 43 /* medium-density F103: IRQ 0..42 */

#pragma GCC diagnostic ignored "-Woverride-init"
/* every entry defaults to Default_Handler (faults, unused IRQs), then the ones we use */
__attribute__((section(".isr_vector"), used)) static void (*const vectors[16 + IRQ_COUNT])(void) = {
    [2 ... 16 + IRQ_COUNT - 1] = Default_Handler,
    [0] = (void (*)(void))(&_estack),
    [1] = Reset_Handler,
    [7 ... 10] = 0, /* reserved */
    [13] = 0,       /* reserved */
    [15] = SysTick_Handler,
    [16 + USART1_IRQN] = USART1_IRQHandler,
};
