/* Byte-fed line assembler with a bounded length (protocol "Line discipline"). */
#ifndef FW_LINE_H
#define FW_LINE_H

#include "fw_types.h"

#define FW_LINE_MAX 64

typedef enum {
    FW_LINE_NONE = 0,     /**< no line completed by this byte */
    FW_LINE_READY = 1,    /**< a line of printable ASCII/TAB is in buf[0..len) */
    FW_LINE_TOO_LONG = 2, /**< more than FW_LINE_MAX characters (CR not counted) */
    FW_LINE_BAD_CHAR = 3, /**< a byte outside 0x20..0x7E (except TAB/CR/LF) was seen */
    FW_LINE_LOST = 4,     /**< bytes of this line were lost on the way (receive overrun) */
} fw_line_event_t;

typedef struct {
    char buf[FW_LINE_MAX + 1];
    uint8_t len;
    uint8_t overflow;
    uint8_t bad;
    uint8_t lost; /**< bytes were lost before one of this line's bytes (or its LF) */
    uint8_t done; /**< the previous byte completed a line: start afresh */
} fw_line_t;

void fw_line_reset(fw_line_t *l);

/** Bytes were lost right before the next byte fed: the line that byte belongs to (if it is an
 *  LF: the line it ends) is answered LOST. */
void fw_line_mark_lost(fw_line_t *l);

/** Feed one received byte. On LF returns the event and leaves buf/len valid until the next feed.
 *  A lost line outranks a too-long one (a lost LF joins two lines), which outranks a bad one. */
fw_line_event_t fw_line_feed(fw_line_t *l, uint8_t b);

#endif
