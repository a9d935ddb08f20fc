/* STM32F103 board layer (register level): clocks, GPIO, USART1 + RX ring, SPI1, SysTick, DWT.
 * Every hardware wait is bounded by an iteration count. */
#ifndef BOARD_H
#define BOARD_H

#include "fw.h"
#include "ring.h"

/** Iterations of a bounded register wait (about 28 ms at 72 MHz, longer than one byte at
 *  1200 baud; in QEMU, where RCC never becomes ready, the boot continues after it). */
#define BOARD_WAIT_LIMIT 400000u
/** Iterations of a clock-ready wait (HSERDY/PLLRDY/SWS): about 50 ms on the 8 MHz HSI,
 *  well above the HSE start-up time (2 ms typ.). */
#define BOARD_CLOCK_WAIT_LIMIT 60000u

typedef struct {
    uint32_t sysclk_hz;   /**< 72 MHz from HSE x 9, or 8 MHz after the HSI fallback */
    uint8_t hse_ok;       /**< HSE and PLL came up */
    uint8_t dwt_ok;       /**< DWT CYCCNT counts (absent in QEMU) */
    uint32_t wait_timeouts; /**< bounded waits that ran out */
} board_info_t;

extern board_info_t board_info;
extern ring_t board_rx;
extern fw_t board_fw;

/** Clock tree: HSE 8 MHz x PLL 9 = 72 MHz (2 flash wait states, APB1 /2), HSI fallback. */
uint32_t board_clock_init(void);
void board_gpio_init(void);
void board_usart_init(uint32_t brr);
void board_spi_init(uint32_t div);
void board_systick_init(uint32_t core_hz);
void board_dwt_init(void);
/** Microseconds since boot (SysTick 1 kHz interrupt + current-value interpolation). */
uint64_t board_micros(void);
/** Short delay of at least n core cycles (DWT when present, else a counted loop). */
void board_delay_cycles(uint32_t n);

void board_usart_put(void *ctx, uint8_t b);
void board_usart_wait(void *ctx, fw_pacing_t p);
void board_usart_set_brr(void *ctx, uint32_t brr);
void board_spi_set_div(void *ctx, uint32_t div);
void board_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n);
uint64_t board_ticks(void *ctx);
/** Unrecoverable fault: reset (hardware) or exit QEMU with status 3 (QEMU build). */
void board_fatal(void);

#endif
