/* A timing model of the STM32F1 USART transmitter (TDR + shift register), used where the
 * line itself does not pace the bytes: the SIL's virtual clock and the QEMU board (QEMU's
 * USART transmits instantly). Times in ps (2^64 ps = 213 days). Matches benchctl.timing.frame_period_s:
 * a byte is byte_bits bit times; under TC pacing the next byte is written tc_idle_bits
 * after the previous one completed; under B2B it is written as soon as TXE is set. */
#ifndef UART_MODEL_H
#define UART_MODEL_H

#include "fw_types.h"

typedef struct {
    uint64_t bit_ps;        /**< one bit time in ps (brr / clk) */
    uint32_t byte_bits_x10; /**< bit times per character x10 (100 = 8N1) */
    uint32_t tc_idle_x10;   /**< extra idle bit times x10 under TC pacing (11 = 1.1) */
    uint32_t b2b_idle_x10;  /**< extra idle bit times x10 under B2B pacing */
    uint64_t line_end_ps;   /**< when the last written byte has left the shift register */
    uint64_t txe_ps;        /**< when TDR becomes empty again */
} uart_model_t;

void uart_model_init(uart_model_t *m, uint32_t brr, uint32_t clk_hz);
void uart_model_set_brr(uart_model_t *m, uint32_t brr, uint32_t clk_hz);
/** A byte is written to TDR at time now. */
void uart_model_put(uart_model_t *m, uint64_t now_ps);
/** Earliest time (>= now) the next byte may be written under the given pacing. */
uint64_t uart_model_ready(const uart_model_t *m, uint64_t now_ps, fw_pacing_t p);

#endif
