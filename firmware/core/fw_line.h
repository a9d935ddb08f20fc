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
} fw_line_event_t;

typedef struct {
    char buf[FW_LINE_MAX + 1];
    uint8_t len;
    uint8_t overflow;
    uint8_t bad;
    uint8_t done; /**< the previous byte completed a line: start afresh */
} fw_line_t;

void fw_line_reset(fw_line_t *l);

/** Feed one received byte. On LF returns the event and leaves buf/len valid until the next feed. */
fw_line_event_t fw_line_feed(fw_line_t *l, uint8_t b);

#endif
