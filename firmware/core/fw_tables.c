/* Configuration tables (see fw_tables.h). */
#include "fw_tables.h"

static const char *const odr_text[16] = {
    "0.10", "0.20", "0.39", "0.78", "1.56", "3.13", "6.25", "12.5",
    "25",   "50",   "100",  "200",  "400",  "800",  "1600", "3200",
};

/* Canonical text values in micro-Hz (accepted exactly, like adxl346.rate_code). */
static const uint64_t odr_text_micro[16] = {
    100000ULL,   200000ULL,   390000ULL,   780000ULL,    1560000ULL,   3130000ULL,
    6250000ULL,  12500000ULL, 25000000ULL, 50000000ULL,  100000000ULL, 200000000ULL,
    400000000ULL, 800000000ULL, 1600000000ULL, 3200000000ULL,
};

const char *fw_odr_text(unsigned code) { return code < 16 ? odr_text[code] : "?"; }

int fw_rate_code(uint64_t v)
{
    /* nominal(code) = 3200 / 2^(15-code) Hz; accept |v - nominal| <= 2 % of nominal:
     * |v * 2^(15-code) - 3200e6| * 50 <= 3200e6 (all in micro-Hz). */
    const uint64_t full = 3200ULL * FW_MICRO;
    if (v > 10000ULL * FW_MICRO) return -1;
    for (unsigned code = 0; code < 16; code++) {
        uint64_t scaled = v << (15 - code);
        uint64_t diff = scaled > full ? scaled - full : full - scaled;
        if (diff * 50ULL <= full || v == odr_text_micro[code]) return (int)code;
    }
    return -1;
}

uint64_t fw_odr_period_ticks(unsigned code, uint32_t tick_hz)
{
    return ((uint64_t)tick_hz << (15 - (code & 15))) / 3200ULL;
}

int fw_range_code(uint64_t g)
{
    switch (g) {
    case 2: return 0;
    case 4: return 1;
    case 8: return 2;
    case 16: return 3;
    default: return -1;
    }
}

uint8_t fw_data_format(unsigned range_code, int full_res)
{
    return (uint8_t)((full_res ? ADXL_DATA_FORMAT_FULL_RES : 0) | (range_code & 3));
}

uint8_t fw_axis_reg(unsigned axis) { return (uint8_t)(ADXL_REG_DATAX0 + 2 * (axis % 3)); }

uint32_t fw_spi_divider(uint64_t req, uint32_t clk_hz)
{
    uint64_t limit = req < (uint64_t)ADXL_SPI_MAX_HZ * FW_MICRO ? req : (uint64_t)ADXL_SPI_MAX_HZ * FW_MICRO;
    for (uint32_t div = 2; div <= 256; div <<= 1) {
        /* clk/div exact in micro-Hz for every power-of-two divider of a 72/8 MHz clock */
        if ((uint64_t)clk_hz * FW_MICRO / div <= limit) return div;
    }
    return 0;
}

uint32_t fw_spi_br_bits(uint32_t div)
{
    uint32_t br = 0;
    while (div > 2 && br < 7) {
        div >>= 1;
        br++;
    }
    return br;
}

uint32_t fw_usart_brr(uint64_t baud, uint32_t clk_hz)
{
    if (baud < FW_BAUD_MIN * FW_MICRO || baud > FW_BAUD_MAX * FW_MICRO) return 0;
    uint64_t num = (uint64_t)clk_hz * FW_MICRO;
    uint64_t brr = (num + baud / 2) / baud; /* floor(clk/baud + 0.5) */
    if (brr < FW_BRR_MIN || brr > FW_BRR_MAX) return 0;
    uint64_t got = brr * baud; /* achieved/requested - 1 = num/got - 1 */
    uint64_t diff = got > num ? got - num : num - got;
    if (diff * 50ULL > got) return 0; /* |num/got - 1| > 2 % */
    return (uint32_t)brr;
}

uint32_t fw_achieved_baud(uint32_t brr, uint32_t clk_hz)
{
    return brr ? (uint32_t)(((uint64_t)clk_hz + brr / 2) / brr) : 0;
}

int32_t fw_baud_error_ppm(uint64_t baud, uint32_t brr, uint32_t clk_hz)
{
    /* achieved/requested - 1 = clk / (brr * baud) - 1, in ppm (baud in micro-units) */
    int64_t num = (int64_t)((uint64_t)clk_hz * FW_MICRO);
    int64_t got = (int64_t)((uint64_t)brr * baud);
    if (got == 0) return 0;
    return (int32_t)((num - got) * 1000000LL / got);
}

void fw_frame_encode(uint8_t out[FW_FRAME_BYTES], const uint8_t sample[2])
{
    out[0] = FW_FRAME_SYNC;
    out[1] = sample[0];
    out[2] = sample[1];
}
