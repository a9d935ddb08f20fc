/* ADXL346 driver (see adxl346.h). */
#include "adxl346.h"
#include "fw_tables.h"

void adxl_init(adxl_t *a, adxl_bus_t bus)
{
    a->bus = bus;
    a->devid = 0;
    a->discard_pending = 0;
}

uint8_t adxl_read_reg(adxl_t *a, uint8_t reg)
{
    uint8_t tx[2] = {(uint8_t)(ADXL_SPI_READ | (reg & 0x3F)), 0};
    uint8_t rx[2] = {0, 0};
    a->bus.xfer(a->bus.ctx, tx, rx, 2);
    return rx[1];
}

void adxl_write_reg(adxl_t *a, uint8_t reg, uint8_t value)
{
    uint8_t tx[2] = {(uint8_t)(reg & 0x3F), value};
    uint8_t rx[2];
    a->bus.xfer(a->bus.ctx, tx, rx, 2);
}

void adxl_read_multi(adxl_t *a, uint8_t reg, uint8_t *out, uint32_t n)
{
    uint8_t tx[7] = {(uint8_t)(ADXL_SPI_READ | ADXL_SPI_MB | (reg & 0x3F)), 0, 0, 0, 0, 0, 0};
    uint8_t rx[7] = {0, 0, 0, 0, 0, 0, 0};
    if (n > 6) n = 6;
    a->bus.xfer(a->bus.ctx, tx, rx, n + 1);
    for (uint32_t i = 0; i < n; i++) out[i] = rx[i + 1];
}

int adxl_devid_ok(uint8_t devid) { return devid == ADXL_DEVID_ADXL346 || devid == ADXL_DEVID_ADXL345; }

int adxl_probe(adxl_t *a)
{
    a->devid = adxl_read_reg(a, ADXL_REG_DEVID);
    return adxl_devid_ok(a->devid);
}

void adxl_apply(adxl_t *a, uint8_t bw_rate, uint8_t data_format)
{
    uint8_t junk[6];
    adxl_write_reg(a, ADXL_REG_POWER_CTL, 0x00);
    adxl_read_multi(a, ADXL_REG_DATAX0, junk, 6); /* clears a stale DATA_READY */
    adxl_write_reg(a, ADXL_REG_BW_RATE, bw_rate);
    adxl_write_reg(a, ADXL_REG_DATA_FORMAT, data_format);
    adxl_write_reg(a, ADXL_REG_POWER_CTL, ADXL_POWER_CTL_MEASURE);
    a->discard_pending = 1;
}

void adxl_read_sample(adxl_t *a, uint8_t reg_lo, fw_readmode_t mode, uint8_t out[2])
{
    if (mode == FW_READ_BURST) {
        adxl_read_multi(a, reg_lo, out, 2);
    } else {
        out[0] = adxl_read_reg(a, reg_lo);
        out[1] = adxl_read_reg(a, (uint8_t)(reg_lo + 1));
    }
}

void adxl_note_write(adxl_t *a, uint8_t reg, uint8_t old_value, uint8_t value)
{
    if (reg == ADXL_REG_POWER_CTL && (value & ADXL_POWER_CTL_MEASURE) &&
        !(old_value & ADXL_POWER_CTL_MEASURE))
        a->discard_pending = 1;
}
