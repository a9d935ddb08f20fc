/* Virtual board (see vboard.h). */
#include "vboard.h"
#include "fw_tables.h"

static void vb_put(void *ctx, uint8_t b)
{
    vboard_t *vb = (vboard_t *)ctx;
    uart_model_put(&vb->uart, vb->now_ps);
    if (vb->sink) vb->sink(vb->sink_ctx, b);
}

static void vb_tx_wait(void *ctx, fw_pacing_t p)
{
    vboard_t *vb = (vboard_t *)ctx;
    vb->now_ps = uart_model_ready(&vb->uart, vb->now_ps, p);
}

static void vb_set_brr(void *ctx, uint32_t brr)
{
    vboard_t *vb = (vboard_t *)ctx;
    vb->brr = brr;
    uart_model_set_brr(&vb->uart, brr, VBOARD_CLK_HZ);
}

static void vb_set_spi_div(void *ctx, uint32_t div) { ((vboard_t *)ctx)->spi_div = div; }

static uint64_t vb_ticks(void *ctx) { return ((vboard_t *)ctx)->now_ps / 1000000u; }

static uint64_t vb_now_ns(void *ctx) { return ((vboard_t *)ctx)->now_ps / 1000u; }

static void vb_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    vboard_t *vb = (vboard_t *)ctx;
    /* each data byte is latched at the end of its transaction */
    vb->now_ps += (uint64_t)n * 8u * vb->spi_div * 1000000000000ULL / VBOARD_CLK_HZ + vb->cs_gap_ps;
    fake_adxl_xfer(&vb->sensor, tx, rx, n);
}

void vboard_init(vboard_t *vb, const char *board, uint32_t seed,
                 void (*sink)(void *ctx, uint8_t b), void *sink_ctx)
{
    vb->now_ps = 0;
    vb->brr = 625;
    vb->spi_div = 32;
    vb->cs_gap_ps = 1000000u;
    vb->sink = sink;
    vb->sink_ctx = sink_ctx;
    uart_model_init(&vb->uart, vb->brr, VBOARD_CLK_HZ);
    fake_adxl_init(&vb->sensor, vb_now_ns, vb, seed);
    vb->port.ctx = vb;
    vb->port.put = vb_put;
    vb->port.tx_wait = vb_tx_wait;
    vb->port.set_brr = vb_set_brr;
    vb->port.set_spi_div = vb_set_spi_div;
    vb->port.ticks = vb_ticks;
    vb->port.tick_hz = VBOARD_TICK_HZ;
    vb->port.usart_clk_hz = VBOARD_CLK_HZ;
    vb->port.spi_clk_hz = VBOARD_CLK_HZ;
    vb->port.board = board;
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

uint32_t vboard_baud(const vboard_t *vb) { return fw_achieved_baud(vb->brr, VBOARD_CLK_HZ); }
