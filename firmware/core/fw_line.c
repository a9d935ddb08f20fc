/* Line assembler (see fw_line.h). A line both too long and poisoned reports TOO_LONG; a line
 * that lost bytes reports LOST before either. */
#include "fw_line.h"

void fw_line_reset(fw_line_t *l)
{
    l->len = 0;
    l->overflow = 0;
    l->bad = 0;
    l->lost = 0;
    l->done = 0;
    l->buf[0] = '\0';
}

void fw_line_mark_lost(fw_line_t *l)
{
    if (l->done) fw_line_reset(l);
    l->lost = 1;
}

fw_line_event_t fw_line_feed(fw_line_t *l, uint8_t b)
{
    if (l->done) fw_line_reset(l);
    if (b == '\r') return FW_LINE_NONE;
    if (b == '\n') {
        l->buf[l->len] = '\0';
        l->done = 1;
        if (l->lost) return FW_LINE_LOST;
        if (l->overflow) return FW_LINE_TOO_LONG;
        if (l->bad) return FW_LINE_BAD_CHAR;
        return FW_LINE_READY;
    }
    if (l->overflow) return FW_LINE_NONE;
    if (l->len >= FW_LINE_MAX) {
        l->overflow = 1;
        return FW_LINE_NONE;
    }
    if (!((b >= 0x20 && b <= 0x7E) || b == '\t')) {
        l->bad = 1;
        b = '?';
    }
    l->buf[l->len++] = (char)b;
    return FW_LINE_NONE;
}
