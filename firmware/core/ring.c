/* Ring buffer (see ring.h). Indices are free-running 16-bit counters. Only the producer writes
 * the loss bits (for every slot it fills, set or clear), so the consumer only reads them. */
#include "ring.h"

void ring_init(ring_t *r)
{
    r->head = 0;
    r->tail = 0;
    r->loss_pending = 0;
    r->overflows = 0;
}

int ring_full(const ring_t *r) { return (uint16_t)(r->head - r->tail) >= RING_SIZE; }

void ring_note_loss(ring_t *r) { r->loss_pending = 1; }

int ring_put(ring_t *r, uint8_t b)
{
    uint16_t head = r->head;
    if (ring_full(r)) {
        r->overflows++;
        r->loss_pending = 1;
        return 0;
    }
    unsigned slot = head & (RING_SIZE - 1);
    uint8_t bit = (uint8_t)(1u << (slot & 7u));
    if (r->loss_pending) r->lost[slot >> 3] |= bit;
    else r->lost[slot >> 3] &= (uint8_t)~bit;
    r->loss_pending = 0;
    r->buf[slot] = b;
    r->head = (uint16_t)(head + 1);
    return 1;
}

int ring_get(ring_t *r)
{
    uint16_t tail = r->tail;
    if (tail == r->head) return -1;
    unsigned slot = tail & (RING_SIZE - 1);
    int b = r->buf[slot];
    if (r->lost[slot >> 3] & (1u << (slot & 7u))) b |= RING_LOST;
    r->tail = (uint16_t)(tail + 1);
    return b;
}

void ring_flush(ring_t *r)
{
    r->tail = r->head;
    r->loss_pending = 0;
}
