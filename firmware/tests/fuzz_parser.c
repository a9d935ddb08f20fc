/* libFuzzer target: arbitrary bytes into the real firmware core on the virtual board.
 * Invariants: no crash/UB (ASan/UBSan), no hang (every stream is stopped within a bounded
 * number of steps), and afterwards the device still answers PING with exactly OK PONG. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "vboard.h"

#define STEPS_PER_BYTE 4
#define MAX_STOP_STEPS 100000

typedef struct {
    unsigned char tail[16];
    size_t n;
} sink_t;

static void sink(void *ctx, uint8_t b)
{
    sink_t *s = (sink_t *)ctx;
    memmove(s->tail, s->tail + 1, sizeof s->tail - 1);
    s->tail[sizeof s->tail - 1] = b;
    s->n++;
}

static void feed(vboard_t *vb, const char *s)
{
    while (*s) fw_rx_byte(&vb->fw, (uint8_t)*s++);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static vboard_t vb;
    static sink_t out;
    memset(&out, 0, sizeof out);
    vboard_init(&vb, "fuzz", 1, sink, &out);
    vboard_boot(&vb);
    for (size_t i = 0; i < size; i++) {
        fw_rx_byte(&vb.fw, data[i]);
        for (int k = 0; k < STEPS_PER_BYTE; k++) fw_step(&vb.fw);
    }
    /* end any stream: a STOP line on its own */
    feed(&vb, "\nSTOP\n");
    for (int k = 0; k < MAX_STOP_STEPS && fw_streaming(&vb.fw); k++) fw_step(&vb.fw);
    if (fw_streaming(&vb.fw)) abort(); /* STOP must end a stream within one frame */
    feed(&vb, "\nPING\n");
    fw_step(&vb.fw);
    static const char want[] = "OK PONG\r\n";
    if (memcmp(out.tail + sizeof out.tail - (sizeof want - 1), want, sizeof want - 1) != 0)
        abort();
    return 0;
}
