/* Number parsing of protocol arguments: decimal integers/decimals and 0x hex. */
#ifndef FW_NUM_H
#define FW_NUM_H

#include "fw_types.h"

typedef enum { FW_NUM_OK = 0, FW_NUM_SYNTAX = 1, FW_NUM_RANGE = 2 } fw_num_status_t;

typedef struct {
    uint64_t micro;  /**< value x 1e6 (fraction digits beyond 6 are dropped) */
    uint64_t whole;  /**< integer part */
    int is_integer;  /**< no fraction written (hex or plain digits) */
} fw_num_t;

/** Largest accepted integer part (values above parse as FW_NUM_RANGE). */
#define FW_NUM_MAX_WHOLE 999999999999ULL

/** Parse s[0..n): "123", "0.78", "12.5", "0x2C". A well-formed negative number ("-1"):
 *  FW_NUM_RANGE (value not allowed, ERR 102). Exponents, "+", junk: FW_NUM_SYNTAX. */
fw_num_status_t fw_parse_number(const char *s, size_t n, fw_num_t *out);

/** Case-insensitive compare of a token against an upper-case keyword. */
int fw_token_is(const char *s, size_t n, const char *upper_kw);

#endif
