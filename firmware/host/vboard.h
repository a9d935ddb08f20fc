/* A virtual board for the host: the real core + driver against the fake ADXL346 on a
 * virtual MCU clock (ps). Bytes written by the firmware advance the clock through the USART
 * timing model (uart_model.h), SPI transactions advance it by 8 bits per byte at the SPI
 * clock plus a chip-select gap (1 us, the profile's spi_cs_gap_s), and idle time can be
 * added with vboard_idle_until(). Used by the host tests and the SIL executable. */
#ifndef VBOARD_H
#define VBOARD_H

#include "fake_adxl346.h"
#include "fw.h"
#include "uart_model.h"

#define VBOARD_CLK_HZ 72000000u
#define VBOARD_TICK_HZ 1000000u

typedef struct {
    uint64_t now_ps;
    uart_model_t uart;
    uint32_t brr;
    uint32_t spi_div;
    uint32_t cs_gap_ps;
    fake_adxl_t sensor;
    void (*sink)(void *ctx, uint8_t b); /**< receives every byte the firmware transmits */
    void *sink_ctx;
    fw_port_t port;
    fw_t fw;
} vboard_t;

/** Set up the board (clock 0, fake sensor present at 0.972); vb->sensor may be adjusted next. */
void vboard_init(vboard_t *vb, const char *board, uint32_t seed,
                 void (*sink)(void *ctx, uint8_t b), void *sink_ctx);
/** Power the firmware up (fw_init: defaults, 115200, sensor probed and configured). */
void vboard_boot(vboard_t *vb);
/** Let idle time pass: the clock moves to t (never backwards). */
void vboard_idle_until(vboard_t *vb, uint64_t t_ps);
/** The firmware's achieved USART baud (from its BRR). */
uint32_t vboard_baud(const vboard_t *vb);

#endif
