/* Shared small types of the portable firmware core (no register access). */
#ifndef FW_TYPES_H
#define FW_TYPES_H

#include <stddef.h>
#include <stdint.h>

/** How the stream waits between bytes: TC = transmission complete, B2B = TXE only. */
typedef enum { FW_PACING_TC = 0, FW_PACING_B2B = 1 } fw_pacing_t;

/** How one sample is read: PAIR = two single-byte reads, BURST = one multi-byte read. */
typedef enum { FW_READ_PAIR = 0, FW_READ_BURST = 1 } fw_readmode_t;

#endif
