/* Single-producer (ISR) / single-consumer (main loop) byte ring buffer. A byte can carry a
 * mark "bytes were lost before this one" (a USART overrun, or a byte the full ring dropped),
 * so the line it belongs to is rejected instead of executed with a changed argument. */
#ifndef RING_H
#define RING_H

#include "fw_types.h"

#define RING_SIZE 256u /* power of two */
/** ring_get() ORs this into a byte that bytes were lost before. */
#define RING_LOST 0x100

typedef struct {
    volatile uint8_t buf[RING_SIZE];
    volatile uint8_t lost[RING_SIZE / 8]; /* written by the producer only: one bit per slot */
    volatile uint16_t head; /* written by the producer only */
    volatile uint16_t tail; /* written by the consumer only */
    volatile uint8_t loss_pending; /* the next stored byte gets the mark (set by the producer) */
    volatile uint32_t overflows; /* bytes dropped because the ring was full */
} ring_t;

void ring_init(ring_t *r);
/** Producer side: store a byte; returns 0 when full (the byte is dropped, counted in
 *  overflows, and the next stored byte carries the loss mark). */
int ring_put(ring_t *r, uint8_t b);
/** Producer side: bytes were lost before the next one (e.g. the USART reported an overrun). */
void ring_note_loss(ring_t *r);
/** Producer side: 1 when the next ring_put would fail. */
int ring_full(const ring_t *r);
/** Consumer side: next byte (| RING_LOST when bytes were lost before it), or -1 when empty. */
int ring_get(ring_t *r);
/** Consumer side: discard everything received so far (and a loss not yet attached to a byte:
 *  what it damaged is discarded too). */
void ring_flush(ring_t *r);

#endif
