/* USART transmit timing model (see uart_model.h). Times in ps. */
#include "uart_model.h"

void uart_model_set_brr(uart_model_t *m, uint32_t brr, uint32_t clk_hz)
{
    m->bit_ps = (uint64_t)brr * 1000000000000ULL / clk_hz;
}

void uart_model_init(uart_model_t *m, uint32_t brr, uint32_t clk_hz)
{
    m->byte_bits_x10 = 100;
    m->tc_idle_x10 = 11;
    m->b2b_idle_x10 = 0;
    m->line_end_ps = 0;
    m->txe_ps = 0;
    uart_model_set_brr(m, brr, clk_hz);
}

void uart_model_put(uart_model_t *m, uint64_t now)
{
    uint64_t start = now > m->line_end_ps ? now : m->line_end_ps;
    m->txe_ps = start;
    m->line_end_ps = start + m->bit_ps * m->byte_bits_x10 / 10u;
}

uint64_t uart_model_ready(const uart_model_t *m, uint64_t now, fw_pacing_t p)
{
    uint64_t t;
    if (p == FW_PACING_TC)
        t = m->line_end_ps + m->bit_ps * m->tc_idle_x10 / 10u;
    else
        t = m->txe_ps + m->bit_ps * m->b2b_idle_x10 / 10u;
    return t > now ? t : now;
}
