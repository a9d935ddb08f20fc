/* ADXL346 driver against a small bus interface (SPI mode 3 is the board's job).
 * Command byte: bit 7 = read, bit 6 = multi-byte (auto-increment), bits 5:0 = register. */
#ifndef ADXL346_H
#define ADXL346_H

#include "fw_types.h"

/** One chip-select-framed SPI transaction of n bytes (n <= 8): CS low, exchange, CS high. */
typedef struct {
    void (*xfer)(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n);
    void *ctx;
} adxl_bus_t;

typedef struct {
    adxl_bus_t bus;
    uint8_t devid;           /**< DEVID read at the last probe */
    uint8_t discard_pending; /**< Measure was entered: the first sample must be discarded */
} adxl_t;

void adxl_init(adxl_t *a, adxl_bus_t bus);
uint8_t adxl_read_reg(adxl_t *a, uint8_t reg);
void adxl_write_reg(adxl_t *a, uint8_t reg, uint8_t value);
/** Multi-byte read (MB bit) of n <= 6 consecutive registers starting at reg. */
void adxl_read_multi(adxl_t *a, uint8_t reg, uint8_t *out, uint32_t n);
/** Read DEVID once (never spins); returns 1 when it is 0xE6 (ADXL346) or 0xE5 (ADXL345). */
int adxl_probe(adxl_t *a);
int adxl_devid_ok(uint8_t devid);
/** Standby, BW_RATE, DATA_FORMAT, then Measure; arms the first-sample discard. */
void adxl_apply(adxl_t *a, uint8_t bw_rate, uint8_t data_format);
/** Read one axis sample: out[0] = DATAx0 (low), out[1] = DATAx1 (high). */
void adxl_read_sample(adxl_t *a, uint8_t reg_lo, fw_readmode_t mode, uint8_t out[2]);
/** Note a raw register write made through REG: Measure set by hand also arms the discard. */
void adxl_note_write(adxl_t *a, uint8_t reg, uint8_t old_value, uint8_t value);

#endif
