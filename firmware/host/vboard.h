/* A virtual board for the host: the real core + driver against the fake ADXL346 on a
 * virtual MCU clock (ps). Bytes written by the firmware advance the clock through the USART
 * timing model (uart_model.h), SPI transactions advance it by 8 bits per byte at the SPI
 * clock plus a chip-select gap (1 us, the profile's spi_cs_gap_s), and idle time can be
 * added with vboard_idle_until(). Like the STM32 board, the tick count is built from a
 * 32-bit millisecond counter (fw_clock.h) whose start can be set near its wrap, received
 * bytes can go through a ring that a baud switch flushes, and SPI / TX waits can be made to
 * time out. Used by the host tests, the fuzz targets and the SIL executable. */
#ifndef VBOARD_H
#define VBOARD_H

#include "fake_adxl346.h"
#include "fw.h"
#include "ring.h"
#include "uart_model.h"

#define VBOARD_CLK_HZ 72000000u
#define VBOARD_TICK_HZ 1000000u
/** Virtual time a timed-out wait costs (the STM32 board's limits: SPI 2 ms, TX 20 ms). */
#define VBOARD_SPI_TIMEOUT_PS 2000000000ULL
#define VBOARD_TX_TIMEOUT_PS 20000000000ULL

typedef struct {
    uint64_t now_ps;        /**< the MCU's clock (its ticks, baud and SPI follow it) */
    uint32_t clk_hz;        /**< USART1/SPI1 kernel clock: VBOARD_CLK_HZ, 8 MHz on the HSI */
    int32_t mcu_ppm;        /**< MCU clock error: it runs this much fast against true time */
    uart_model_t uart;
    uint32_t brr;
    uint32_t spi_div;
    uint32_t cs_gap_ps;
    fake_adxl_t sensor;
    void (*sink)(void *ctx, uint8_t b); /**< receives every byte the firmware transmits */
    void *sink_ctx;
    fw_port_t port;
    fw_t fw;
    /* the board's millisecond counter starts here (0 on hardware; near 2^32 to test the wrap) */
    uint32_t ms_start;
    /* receive ring between "interrupt" (vboard_rx) and main loop (vboard_poll) */
    ring_t rx;
    /* fault injection: after *_delay more successful calls, the next *_fail calls time out */
    uint32_t spi_delay, spi_fail;
    uint32_t tx_delay, tx_fail;
    uint32_t spi_div_fail; /**< the next this many set_spi_div calls report a busy bus */
    /* checks */
    uint32_t brr_while_busy; /**< set_brr while a byte was still on the line (must stay 0) */
    uint32_t spi_xfers;      /**< SPI transactions attempted */
} vboard_t;

/** Set up the board (clock 0, fake sensor present at 0.972); vb->sensor may be adjusted next.
 *  The fake sensor keeps true time: the MCU's clock divided by (1 + mcu_ppm / 10^6). */
void vboard_init(vboard_t *vb, const char *board, uint32_t seed,
                 void (*sink)(void *ctx, uint8_t b), void *sink_ctx);
/** Before vboard_boot: the MCU on its HSI (CLK=HSI, 8 MHz kernel clocks) or the HSE. */
void vboard_use_hsi(vboard_t *vb, int hsi);
/** Power the firmware up (fw_init: defaults, 115200, sensor probed and configured). */
void vboard_boot(vboard_t *vb);
/** Let idle time pass: the clock moves to t (never backwards). */
void vboard_idle_until(vboard_t *vb, uint64_t t_ps);
/** The firmware's achieved USART baud (from its BRR). */
uint32_t vboard_baud(const vboard_t *vb);
/** Bytes arriving from the host: into the ring (fed to the core by vboard_poll, and by this
 *  call itself whenever the ring is full), like the board's receive interrupt. */
void vboard_rx(vboard_t *vb, const uint8_t *data, size_t n);
/** A receive overrun, as the board's interrupt reports it: bytes between the last one received
 *  and the next were lost (the next byte carries the ring's loss mark). */
void vboard_rx_overrun(vboard_t *vb);
/** The main loop's drain: feed every byte in the ring to fw_rx_byte (fw_rx_lost first for a
 *  byte carrying the loss mark). */
void vboard_poll(vboard_t *vb);

#endif
