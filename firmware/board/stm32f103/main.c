/* STM32F103 Blue Pill firmware entry: board bring-up, then the protocol main loop.
 * Built with -DBOARD_QEMU (qemu.c adds the QEMU pieces) for stm32vldiscovery. */
#include "board.h"
#include "fw_tables.h"

#ifdef BOARD_QEMU
#include "qemu.h"
#define BOARD_NAME "stm32vldiscovery-qemu"
#else
#define BOARD_NAME "stm32f103-bluepill"
#endif

static fw_port_t port;

int main(void)
{
#ifdef BOARD_QEMU
    /* QEMU drops received bytes while the USART is disabled: enable it first thing */
    board_gpio_init();
    board_usart_init(625u);
#endif
    const char *reset_cause = board_reset_cause();
    board_systick_init(8000000u); /* on the HSI: every wait below is bounded in SysTick ms */
    board_iwdg_init();
    uint32_t sysclk = board_clock_init();
#ifndef BOARD_QEMU
    board_systick_init(sysclk);
    board_gpio_init();
#endif
    board_dwt_init();
#ifdef BOARD_QEMU
    /* QEMU's stm32vldiscovery runs at a fixed 24 MHz whatever RCC says; the USART and SPI
     * ignore their dividers, so the protocol numbers use the bench's nominal 72 MHz. */
    (void)sysclk;
    board_systick_init(QEMU_SYSCLK_HZ);
    uint32_t periph_hz = 72000000u;
    adxl_bus_t bus = qemu_sensor_bus();
#else
    uint32_t periph_hz = sysclk;
    adxl_bus_t bus = {board_spi_xfer, 0};
#endif
#ifndef BOARD_QEMU
    board_usart_init(fw_usart_brr(FW_BAUD_DEFAULT * FW_MICRO, periph_hz));
#endif
    board_spi_init(fw_spi_divider(2250000ULL * FW_MICRO, periph_hz));

    port.ctx = 0;
    port.put = board_usart_put;
    port.tx_wait = board_usart_wait;
    port.set_brr = board_usart_set_brr;
    port.set_spi_div = board_spi_set_div;
    port.rx_flush = board_usart_rx_flush;
    port.ticks = board_ticks;
    port.tick_hz = 1000000u;
    port.usart_clk_hz = periph_hz;
    port.spi_clk_hz = periph_hz;
    port.board = BOARD_NAME;
    port.clock = board_info.hse_ok ? "HSE" : "HSI";
    port.reset_cause = reset_cause;
#ifdef BOARD_QEMU
    qemu_port_init(&port);
#endif
    fw_init(&board_fw, &port, bus);

    /* the only place the watchdog is refreshed: every received byte and every scheduler step
     * (each one bounded in time) */
    for (;;) {
        int b;
        int got = 0;
        while ((b = ring_get(&board_rx)) >= 0) {
            board_iwdg_refresh();
            if (b & RING_LOST) fw_rx_lost(&board_fw); /* overrun or full ring before it */
            fw_rx_byte(&board_fw, (uint8_t)b);
            got = 1;
        }
        board_iwdg_refresh();
        fw_step(&board_fw);
        if (!got && !fw_streaming(&board_fw)) __asm volatile("wfi"); /* SysTick or RX wakes */
    }
}
