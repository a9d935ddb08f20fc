/* Virtual board (see vboard.h). */
#include "vboard.h"
#include "fw_clock.h"
#include "fw_tables.h"

static int inject(uint32_t *delay, uint32_t *fail)
{
    if (*delay) {
        (*delay)--;
        return 0;
    }
    if (*fail) {
        (*fail)--;
        return 1;
    }
    return 0;
}

static void vb_put(void *ctx, uint8_t b)
{
    vboard_t *vb = (vboard_t *)ctx;
    uart_model_put(&vb->uart, vb->now_ps);
    if (vb->sink) vb->sink(vb->sink_ctx, b);
}

static int vb_tx_wait(void *ctx, fw_pacing_t p)
{
    vboard_t *vb = (vboard_t *)ctx;
    if (inject(&vb->tx_delay, &vb->tx_fail)) {
        vb->now_ps += VBOARD_TX_TIMEOUT_PS;
        return 0;
    }
    vb->now_ps = uart_model_ready(&vb->uart, vb->now_ps, p);
    return 1;
}

static int vb_set_brr(void *ctx, uint32_t brr)
{
    vboard_t *vb = (vboard_t *)ctx;
    if (vb->now_ps < vb->uart.line_end_ps) vb->brr_while_busy++; /* would garble that byte */
    vb->brr = brr;
    uart_model_set_brr(&vb->uart, brr, vb->clk_hz);
    return 1;
}

static int vb_set_spi_div(void *ctx, uint32_t div)
{
    vboard_t *vb = (vboard_t *)ctx;
    vb->spi_div = div;
    if (vb->spi_div_fail) {
        vb->spi_div_fail--;
        return 0;
    }
    return 1;
}

static void vb_rx_flush(void *ctx) { ring_flush(&((vboard_t *)ctx)->rx); }

/* the STM32 board's tick: a 32-bit ms counter started at ms_start, its wrap count, and the
 * microseconds within the millisecond, combined by fw_clock_micros */
static uint64_t vb_ticks(void *ctx)
{
    vboard_t *vb = (vboard_t *)ctx;
    uint64_t us = vb->now_ps / 1000000u;
    uint64_t counter = (uint64_t)vb->ms_start + us / 1000u;
    return fw_clock_micros((uint32_t)(counter >> 32), (uint32_t)counter, vb->ms_start,
                           (uint32_t)(us % 1000u));
}

/* the sensor's own clock: true time, i.e. MCU time without the MCU clock's error */
static uint64_t vb_now_ns(void *ctx)
{
    const vboard_t *vb = (const vboard_t *)ctx;
    if (!vb->mcu_ppm) return vb->now_ps / 1000u;
    unsigned __int128 ps = (unsigned __int128)vb->now_ps * 1000000u;
    return (uint64_t)(ps / (uint64_t)(1000000 + (int64_t)vb->mcu_ppm) / 1000u);
}

static int vb_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    vboard_t *vb = (vboard_t *)ctx;
    vb->spi_xfers++;
    if (inject(&vb->spi_delay, &vb->spi_fail)) {
        vb->now_ps += VBOARD_SPI_TIMEOUT_PS;
        return 0;
    }
    /* each data byte is latched at the end of its transaction */
    vb->now_ps += (uint64_t)n * 8u * vb->spi_div * 1000000000000ULL / vb->clk_hz + vb->cs_gap_ps;
    fake_adxl_xfer(&vb->sensor, tx, rx, n);
    return 1;
}

void vboard_init(vboard_t *vb, const char *board, uint32_t seed,
                 void (*sink)(void *ctx, uint8_t b), void *sink_ctx)
{
    vb->now_ps = 0;
    vb->clk_hz = VBOARD_CLK_HZ;
    vb->mcu_ppm = 0;
    vb->brr = 625;
    vb->spi_div = 32;
    vb->cs_gap_ps = 1000000u;
    vb->sink = sink;
    vb->sink_ctx = sink_ctx;
    vb->ms_start = 0;
    ring_init(&vb->rx);
    vb->spi_delay = vb->spi_fail = vb->tx_delay = vb->tx_fail = vb->spi_div_fail = 0;
    vb->brr_while_busy = 0;
    vb->spi_xfers = 0;
    uart_model_init(&vb->uart, vb->brr, vb->clk_hz);
    fake_adxl_init(&vb->sensor, vb_now_ns, vb, seed);
    vb->port.ctx = vb;
    vb->port.put = vb_put;
    vb->port.tx_wait = vb_tx_wait;
    vb->port.set_brr = vb_set_brr;
    vb->port.set_spi_div = vb_set_spi_div;
    vb->port.rx_flush = vb_rx_flush;
    vb->port.ticks = vb_ticks;
    vb->port.tick_hz = VBOARD_TICK_HZ;
    vb->port.usart_clk_hz = VBOARD_CLK_HZ;
    vb->port.spi_clk_hz = VBOARD_CLK_HZ;
    vb->port.board = board;
    vb->port.clock = "HSE";
    vb->port.reset_cause = "POR";
}

void vboard_use_hsi(vboard_t *vb, int hsi)
{
    vb->clk_hz = hsi ? 8000000u : VBOARD_CLK_HZ;
    vb->port.usart_clk_hz = vb->port.spi_clk_hz = vb->clk_hz;
    vb->port.clock = hsi ? "HSI" : "HSE";
    uart_model_set_brr(&vb->uart, vb->brr, vb->clk_hz);
}

void vboard_boot(vboard_t *vb)
{
    adxl_bus_t bus = {vb_spi_xfer, vb};
    fw_init(&vb->fw, &vb->port, bus);
}

void vboard_idle_until(vboard_t *vb, uint64_t t_ps)
{
    if (t_ps > vb->now_ps) vb->now_ps = t_ps;
}

uint32_t vboard_baud(const vboard_t *vb) { return fw_achieved_baud(vb->brr, vb->clk_hz); }

void vboard_poll(vboard_t *vb)
{
    int b;
    while ((b = ring_get(&vb->rx)) >= 0) {
        if (b & RING_LOST) fw_rx_lost(&vb->fw);
        fw_rx_byte(&vb->fw, (uint8_t)b);
    }
}

void vboard_rx(vboard_t *vb, const uint8_t *data, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (ring_full(&vb->rx)) vboard_poll(vb); /* full: the main loop catches up first */
        ring_put(&vb->rx, data[i]);
    }
}

void vboard_rx_overrun(vboard_t *vb) { ring_note_loss(&vb->rx); }
