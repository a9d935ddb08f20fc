/* Host tests of the portable core, the ADXL346 driver and the fake ADXL346 model.
 * Prints "N passed, N failed"; exit status 1 on any failure. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "adxl346.h"
#include "fake_adxl346.h"
#include "fw.h"
#include "fw_line.h"
#include "fw_num.h"
#include "fw_tables.h"
#include "harness.h"
#include "ring.h"
#include "uart_model.h"
#include "vboard.h"

#define M(x) ((uint64_t)((x) * 1000000.0 + 0.5))

/* ---- test bench: the virtual board with its output captured ----------------------------- */

typedef struct {
    vboard_t vb;
    unsigned char out[1 << 20];
    size_t n;
} tb_t;

static void tb_sink(void *ctx, uint8_t b)
{
    tb_t *tb = (tb_t *)ctx;
    if (tb->n < sizeof tb->out - 1) tb->out[tb->n++] = b;
}

static tb_t *tb_new(void)
{
    tb_t *tb = calloc(1, sizeof *tb);
    vboard_init(&tb->vb, "host-test", 1, tb_sink, tb);
    vboard_boot(&tb->vb);
    return tb;
}

static void tb_send(tb_t *tb, const char *bytes, size_t n)
{
    for (size_t i = 0; i < n; i++) fw_rx_byte(&tb->vb.fw, (uint8_t)bytes[i]);
}

/** Run the scheduler until idle (bounded). */
static void tb_run(tb_t *tb)
{
    for (long i = 0; i < 50000000L && fw_streaming(&tb->vb.fw); i++) fw_step(&tb->vb.fw);
    fw_step(&tb->vb.fw);
}

/** Send a line + LF, run until idle, return everything transmitted (NUL-terminated). */
static const char *tb_cmd(tb_t *tb, const char *line)
{
    tb->n = 0;
    tb_send(tb, line, strlen(line));
    tb_send(tb, "\n", 1);
    tb_run(tb);
    tb->out[tb->n] = 0;
    return (const char *)tb->out;
}

/* ---- tables ------------------------------------------------------------------------------ */

static void test_tables(void)
{
    static const char *texts[16] = {"0.10", "0.20", "0.39", "0.78", "1.56", "3.13",
                                    "6.25", "12.5", "25",   "50",   "100",  "200",
                                    "400",  "800",  "1600", "3200"};
    for (unsigned c = 0; c < 16; c++) {
        fw_num_t v;
        CHECK_EQ(fw_parse_number(texts[c], strlen(texts[c]), &v), FW_NUM_OK);
        CHECK_EQ(fw_rate_code(v.micro), c);
        CHECK_STR(fw_odr_text(c), texts[c]);
        /* nominal value 3200/2^(15-c) is accepted too */
        CHECK_EQ(fw_rate_code((3200ULL * FW_MICRO) >> (15 - c)), c);
    }
    CHECK_EQ(fw_rate_code(M(3000)), -1);
    CHECK_EQ(fw_rate_code(M(3136)), 15);  /* -2 % */
    CHECK_EQ(fw_rate_code(M(3135)), -1);
    CHECK_EQ(fw_rate_code(M(3264)), 15);  /* +2 % */
    CHECK_EQ(fw_rate_code(M(0.0977)), 0);
    CHECK_EQ(fw_rate_code(M(1e9)), -1);
    CHECK_EQ(fw_odr_period_ticks(0x0A, 1000000), 10000);
    CHECK_EQ(fw_odr_period_ticks(0x0F, 1000000), 312);

    CHECK_EQ(fw_spi_divider(M(2250000), 72000000), 32);
    CHECK_EQ(fw_spi_divider(M(5000000), 72000000), 16);
    CHECK_EQ(fw_spi_divider(M(20000000), 72000000), 16);
    CHECK_EQ(fw_spi_divider(M(1000000), 72000000), 128);
    CHECK_EQ(fw_spi_divider(M(281250), 72000000), 256);
    CHECK_EQ(fw_spi_divider(M(281249), 72000000), 0);
    CHECK_EQ(fw_spi_divider(M(100000), 72000000), 0);
    CHECK_EQ(fw_spi_br_bits(2), 0);
    CHECK_EQ(fw_spi_br_bits(32), 4);
    CHECK_EQ(fw_spi_br_bits(256), 7);

    /* BRR table of hardware-facts.md (72 MHz) */
    static const struct { double baud; uint32_t brr; } brr[] = {
        {19200, 0x0EA6},  {57600, 0x04E2},  {102400, 0x02BF}, {102800, 0x02BC},
        {103200, 0x02BA}, {103400, 0x02B8}, {103600, 0x02B7}, {103800, 0x02B6},
        {105400, 0x02AB}, {115200, 0x0271}, {921600, 0x004E}, {4500000, 16},
    };
    for (size_t i = 0; i < sizeof brr / sizeof brr[0]; i++)
        CHECK_EQ(fw_usart_brr(M(brr[i].baud), 72000000), brr[i].brr);
    CHECK_EQ(fw_achieved_baud(0x02B7, 72000000), 103597);
    CHECK_EQ(fw_achieved_baud(0x02BF, 72000000), 102418);
    CHECK_EQ(fw_baud_error_ppm(M(102400), 0x02BF, 72000000), 177);
    CHECK_EQ(fw_usart_brr(M(300), 72000000), 0);
    CHECK_EQ(fw_usart_brr(M(1199), 72000000), 0);
    CHECK_EQ(fw_usart_brr(M(1200), 72000000), 60000);
    CHECK_EQ(fw_usart_brr(M(9000000), 72000000), 0);
    CHECK_EQ(fw_usart_brr(M(4400000), 72000000), 0); /* BRR 16: +2.27 % */
    CHECK_EQ(fw_usart_brr(M(115200), 8000000), 69);  /* HSI fallback clock */

    CHECK_EQ(fw_range_code(2), 0);
    CHECK_EQ(fw_range_code(16), 3);
    CHECK_EQ(fw_range_code(3), -1);
    CHECK_EQ(fw_data_format(1, 1), 0x09);
    CHECK_EQ(fw_data_format(0, 0), 0x00);
    CHECK_EQ(fw_axis_reg(0), 0x32);
    CHECK_EQ(fw_axis_reg(1), 0x34);
    CHECK_EQ(fw_axis_reg(2), 0x36);
    uint8_t frame[3];
    const uint8_t sample[2] = {0xCC, 0xFF};
    fw_frame_encode(frame, sample);
    CHECK(frame[0] == 0xCC && frame[1] == 0xCC && frame[2] == 0xFF); /* data bytes unmodified */
}

static void test_numbers(void)
{
    fw_num_t v;
    CHECK_EQ(fw_parse_number("0x2C", 4, &v), FW_NUM_OK);
    CHECK_EQ(v.whole, 0x2C);
    CHECK(v.is_integer);
    CHECK_EQ(fw_parse_number("12.5", 4, &v), FW_NUM_OK);
    CHECK_EQ(v.micro, 12500000);
    CHECK(!v.is_integer);
    CHECK_EQ(fw_parse_number("0.78", 4, &v), FW_NUM_OK);
    CHECK_EQ(v.micro, 780000);
    CHECK_EQ(fw_parse_number("3200", 4, &v), FW_NUM_OK);
    CHECK_EQ(v.whole, 3200);
    CHECK_EQ(fw_parse_number("abc", 3, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("-1", 2, &v), FW_NUM_RANGE);
    CHECK_EQ(fw_parse_number("-", 1, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("--1", 3, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("-x", 2, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("+1", 2, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("1e9", 3, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number(".", 1, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("0x", 2, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("0xG1", 4, &v), FW_NUM_SYNTAX);
    CHECK_EQ(fw_parse_number("99999999999", 11, &v), FW_NUM_OK);
    CHECK_EQ(v.whole, 99999999999LL);
    CHECK_EQ(fw_parse_number("99999999999999999999999", 23, &v), FW_NUM_RANGE);
    CHECK_EQ(fw_parse_number("0xFFFFFFFFFFFFFFFFFF", 20, &v), FW_NUM_RANGE);
    CHECK(fw_token_is("ping", 4, "PING"));
    CHECK(!fw_token_is("pin", 3, "PING"));
    CHECK(!fw_token_is("pings", 5, "PING"));
}

static void test_line(void)
{
    fw_line_t l;
    fw_line_reset(&l);
    char buf[80];
    memset(buf, 'A', sizeof buf);
    for (int i = 0; i < 64; i++) CHECK_EQ(fw_line_feed(&l, 'A'), FW_LINE_NONE);
    CHECK_EQ(fw_line_feed(&l, '\r'), FW_LINE_NONE);
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_READY);
    CHECK_EQ(l.len, 64);
    for (int i = 0; i < 65; i++) fw_line_feed(&l, 'A');
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_TOO_LONG);
    fw_line_feed(&l, 'P');
    fw_line_feed(&l, 0x00);
    fw_line_feed(&l, '\t');
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_BAD_CHAR);
    fw_line_feed(&l, '\r');
    fw_line_feed(&l, 'x');
    fw_line_feed(&l, '\r');
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_READY);
    CHECK_STR(l.buf, "x");
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_READY);
    CHECK_EQ(l.len, 0);
}

static void test_ring(void)
{
    static ring_t r;
    ring_init(&r);
    CHECK_EQ(ring_get(&r), -1);
    for (unsigned i = 0; i < RING_SIZE; i++) CHECK(ring_put(&r, (uint8_t)i));
    CHECK(!ring_put(&r, 1));
    CHECK_EQ(r.overflows, 1);
    int ok = 1;
    for (unsigned i = 0; i < RING_SIZE; i++) ok &= ring_get(&r) == (int)(i & 0xFF);
    CHECK(ok);
    CHECK_EQ(ring_get(&r), -1);
    for (unsigned i = 0; i < 70000; i++) { /* index wrap-around */
        ring_put(&r, (uint8_t)i);
        ok &= ring_get(&r) == (int)(i & 0xFF);
    }
    CHECK(ok);
}

static void test_uart_model(void)
{
    uart_model_t m;
    uart_model_init(&m, 625, 72000000); /* 115200 */
    uint64_t t = 0, start = 0;
    for (int f = 0; f < 100; f++)
        for (int b = 0; b < 3; b++) {
            uart_model_put(&m, t);
            t = uart_model_ready(&m, t, FW_PACING_TC);
        }
    /* 33.3 bit times per frame: 100 x 33.3 x 8680.555 ns */
    CHECK_EQ((t - start) / 1000000, 28906);
    uart_model_init(&m, 625, 72000000);
    t = 0;
    for (int f = 0; f < 100; f++)
        for (int b = 0; b < 3; b++) {
            t = uart_model_ready(&m, t, FW_PACING_B2B);
            uart_model_put(&m, t);
        }
    /* the line is the bottleneck: 30 bit times per frame */
    CHECK_EQ(m.line_end_ps / 1000000, 26041);
}

/* ---- fake sensor and driver -------------------------------------------------------------- */

static uint64_t fake_time_ns;
static uint64_t fake_now(void *ctx)
{
    (void)ctx;
    return fake_time_ns;
}

typedef struct {
    uint8_t log[64][8];
    uint32_t len[64];
    int n;
    fake_adxl_t *inner;
} rec_bus_t;

static void rec_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    rec_bus_t *r = (rec_bus_t *)ctx;
    if (r->n < 64) {
        memcpy(r->log[r->n], tx, n);
        r->len[r->n] = n;
        r->n++;
    }
    fake_adxl_xfer(r->inner, tx, rx, n);
}

static void test_fake_and_driver(void)
{
    static fake_adxl_t f;
    static rec_bus_t rb;
    fake_time_ns = 0;
    fake_adxl_init(&f, fake_now, 0, 7);
    memset(&rb, 0, sizeof rb);
    rb.inner = &f;
    adxl_t a;
    adxl_init(&a, (adxl_bus_t){rec_xfer, &rb});
    CHECK(adxl_probe(&a));
    CHECK_EQ(a.devid, 0xE6);
    CHECK_EQ(rb.log[0][0], 0x80);
    CHECK_EQ(rb.len[0], 2);
    adxl_write_reg(&a, 0x00, 0x12); /* DEVID is read-only */
    CHECK_EQ(adxl_read_reg(&a, 0x00), 0xE6);
    adxl_write_reg(&a, 0x1E, 0x05);
    CHECK_EQ(adxl_read_reg(&a, 0x1E), 0x05);
    CHECK_EQ(rb.log[3][0], 0x1E); /* [1] DEVID write, [2] DEVID read */
    CHECK_EQ(rb.log[3][1], 0x05);

    rb.n = 0;
    adxl_apply(&a, 0x0F, 0x08);
    CHECK(a.discard_pending);
    CHECK_EQ(rb.n, 5);
    CHECK_EQ(rb.log[0][0], 0x2D);
    CHECK_EQ(rb.log[0][1], 0x00);
    CHECK_EQ(rb.log[1][0], 0xF2); /* MB read of the 6 data registers */
    CHECK_EQ(rb.len[1], 7);
    CHECK_EQ(rb.log[2][0], 0x2C);
    CHECK_EQ(rb.log[2][1], 0x0F);
    CHECK_EQ(rb.log[3][0], 0x31);
    CHECK_EQ(rb.log[3][1], 0x08);
    CHECK_EQ(rb.log[4][0], 0x2D);
    CHECK_EQ(rb.log[4][1], 0x08);

    /* no sample before 1.1 ms + one period; DATA_READY set on update, cleared by a data read */
    uint64_t period = fake_adxl_period_ns(&f);
    CHECK_EQ(period, 321502); /* 1/(3200 x 0.972) s */
    fake_time_ns = 1100000 + period - 1;
    CHECK_EQ(adxl_read_reg(&a, 0x30) & 0x80, 0);
    fake_time_ns = 1100000 + period;
    CHECK_EQ(adxl_read_reg(&a, 0x30) & 0x80, 0x80);
    uint8_t s[2];
    rb.n = 0;
    adxl_read_sample(&a, 0x36, FW_READ_BURST, s);
    CHECK_EQ(rb.n, 1);
    CHECK_EQ(rb.log[0][0], 0xF6);
    CHECK_EQ(rb.len[0], 3);
    uint16_t w = fake_adxl_word(&f, 0, 2);
    CHECK_EQ(s[0] | (s[1] << 8), w);
    CHECK((int16_t)w > 230 && (int16_t)w < 282); /* z ~ 1 g at 256 LSB/g */
    CHECK_EQ((int16_t)w & 1, 0);                 /* 3200 Hz full-res: LSB forced to 0 */
    CHECK_EQ(adxl_read_reg(&a, 0x30) & 0x80, 0);
    rb.n = 0;
    adxl_read_sample(&a, 0x32, FW_READ_PAIR, s);
    CHECK_EQ(rb.n, 2);
    CHECK_EQ(rb.log[0][0], 0xB2);
    CHECK_EQ(rb.log[1][0], 0xB3);
    /* MB auto-increment across all six registers */
    uint8_t all[6];
    adxl_read_multi(&a, 0x32, all, 6);
    for (unsigned ax = 0; ax < 3; ax++)
        CHECK_EQ(all[2 * ax] | (all[2 * ax + 1] << 8), fake_adxl_word(&f, 0, ax));
    fake_time_ns += 10 * period;
    adxl_read_multi(&a, 0x32, all, 6);
    CHECK_EQ(f.index, 10);
    /* 10-bit mode at 16 g: 32 LSB/g */
    adxl_write_reg(&a, 0x31, 0x03);
    CHECK(abs((int16_t)fake_adxl_word(&f, 3, 2) - 32) <= 3);
    /* standby: no updates */
    adxl_write_reg(&a, 0x2D, 0x00);
    uint64_t idx = f.index;
    fake_time_ns += 100 * period;
    adxl_read_multi(&a, 0x32, all, 6);
    CHECK_EQ(f.index, idx);
    /* missing sensor reads 0 and is reported, not spun on */
    f.present = 0;
    CHECK(!adxl_probe(&a));
    CHECK_EQ(a.devid, 0x00);
}

/* ---- protocol ---------------------------------------------------------------------------- */

static void test_protocol_basics(void)
{
    tb_t *tb = tb_new();
    CHECK_STR(tb_cmd(tb, "*IDN?"),
              "OK benchctl-fw," FW_VERSION "," FW_BUILD ",host-test,DEVID=0xE6\r\n");
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n");
    CHECK_STR(tb_cmd(tb, "  \tping  "), "OK PONG\r\n");
    CHECK_STR(tb_cmd(tb, ""), "");
    CHECK_STR(tb_cmd(tb, "   "), "");
    CHECK_STR(tb_cmd(tb, "CONF?"), "OK ODR=100 RANGE=2 FULLRES=1 AXIS=X SPI=2250000 BAUD=115200 "
                                   "READMODE=PAIR PACING=TC\r\n");
    CHECK_STR(tb_cmd(tb, "ODR 3200"), "OK 3200\r\n");
    CHECK_STR(tb_cmd(tb, "ODR 0.39"), "OK 0.39\r\n");
    CHECK_STR(tb_cmd(tb, "ODR 0.390625"), "OK 0.39\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x02\r\n");
    CHECK_STR(tb_cmd(tb, "REG 0x2C 0x0F"), "OK\r\n");
    CHECK_STR(tb_cmd(tb, "ODR?"), "OK 0.39\r\n"); /* raw writes do not change the firmware's ODR */
    CHECK_STR(tb_cmd(tb, "RANGE 16"), "OK 16\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x31"), "OK 0x0B\r\n");
    CHECK_STR(tb_cmd(tb, "SPI 4500000.5"), "OK 4500000\r\n");
    CHECK_STR(tb_cmd(tb, "SPI 281250"), "OK 281250\r\n");
    CHECK_STR(tb_cmd(tb, "BAUD?"), "OK 115200 BRR=0x0271\r\n");
    CHECK_STR(tb_cmd(tb, "*RST"), "OK\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x0A\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x2D"), "OK 0x08\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x31"), "OK 0x08\r\n");
    /* errors */
    CHECK_STR(tb_cmd(tb, "FOO"), "ERR 100 unknown command\r\n");
    CHECK(strncmp(tb_cmd(tb, "ODR 3000"), "ERR 102 ODR not allowed (0.10 0.20 0.39", 39) == 0);
    CHECK(strncmp(tb_cmd(tb, "ODR"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "ODR 1 2"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "RANGE 2.5"), "ERR 102 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "REG? 1.5"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "STREAM 4294967296"), "ERR 102 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "A B C D E"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "BAUD 4400000"), "ERR 102 ", 8) == 0);
    char longl[80];
    memset(longl, 'P', 65);
    longl[65] = 0;
    CHECK_STR(tb_cmd(tb, longl), "ERR 103 line too long (max 64)\r\n");
    longl[64] = 0;
    CHECK_STR(tb_cmd(tb, longl), "ERR 100 unknown command\r\n"); /* 64 characters: a line */
    CHECK_STR(tb_cmd(tb, "PI\x01NG"), "ERR 101 bad character\r\n");
    free(tb);
    tb = tb_new();
    const char *s = tb_cmd(tb, "STAT?");
    CHECK(strncmp(s, "OK FRAMES=0 TICKS=", 18) == 0);
    CHECK(strstr(s, " TICKHZ=1000000 RXERR=0 RXOVF=0 CMDERR=0 BAUDFB=0 SENSOR=OK DEVID=0xE6\r\n"));
    tb_cmd(tb, "FOO");
    tb_cmd(tb, "ODR x");
    s = tb_cmd(tb, "STAT?");
    CHECK(strstr(s, " CMDERR=2 "));
    free(tb);
}

static uint64_t parse_field(const char *s, const char *key)
{
    const char *p = strstr(s, key);
    return p ? strtoull(p + strlen(key), 0, 10) : (uint64_t)-1;
}

/** Count frames at the start of out; returns the offset of the first non-frame byte. */
static size_t count_frames(const tb_t *tb, size_t off, unsigned *frames)
{
    *frames = 0;
    while (off + 3 <= tb->n && tb->out[off] == 0xCC) {
        off += 3;
        (*frames)++;
    }
    return off;
}

static void test_stream_timing(const char *pacing, const char *readmode, const char *baud,
                               double frame_period_us)
{
    tb_t *tb = tb_new();
    char cmd[40];
    snprintf(cmd, sizeof cmd, "PACING %s", pacing);
    tb_cmd(tb, cmd);
    snprintf(cmd, sizeof cmd, "READMODE %s", readmode);
    tb_cmd(tb, cmd);
    snprintf(cmd, sizeof cmd, "BAUD %s", baud);
    tb_cmd(tb, cmd);
    tb_cmd(tb, "PING");
    tb_cmd(tb, "ODR 3200");
    const char *out = tb_cmd(tb, "STREAM 1000");
    CHECK(strncmp(out, "OK STREAM 1000\r\n", 16) == 0);
    unsigned frames;
    size_t off = count_frames(tb, 16, &frames);
    CHECK_EQ(frames, 1000);
    const char *end = (const char *)tb->out + off;
    CHECK(strncmp(end, "END FRAMES=1000 TICKS=", 22) == 0);
    CHECK(strstr(end, "STATUS=DONE\r\n") != 0);
    double ticks = (double)parse_field(end, "TICKS=");
    double want = 1000 * frame_period_us;
    if (!(ticks > want * 0.995 && ticks < want * 1.005))
        printf("  %s %s %s: TICKS=%.0f want %.0f\n", pacing, readmode, baud, ticks, want);
    CHECK(ticks > want * 0.995 && ticks < want * 1.005);
    free(tb);
}

static void test_streams(void)
{
    /* frame periods from benchctl.timing.frame_period_s (byte 10 bits, TC idle 1.1 bits,
     * SPI 2.25 MHz, CS gap 1 us, SPI overlapping the last byte) */
    test_stream_timing("TC", "PAIR", "115200", 3 * 11.1 / 115200 * 1e6);
    test_stream_timing("TC", "BURST", "103600", 3 * 11.1 * 625 / 72e6 * 1e6 * 115200 / 103597 *
                                                    (72e6 / 625 / 115200));
    test_stream_timing("TC", "PAIR", "19200", 3 * 11.1 / 19200 * 1e6);
    test_stream_timing("B2B", "PAIR", "115200", 3 * 10.0 / 115200 * 1e6);
    /* 921600 baud, PAIR: SPI (2 x (16 bits / 2.25 MHz + 1 us) = 16.2 us) exceeds one byte
     * (11.1 bits = 12.0 us): period = 3 x 12.025 + (16.22 - 12.025) us */
    test_stream_timing("TC", "PAIR", "921600",
                       (3 * 11.1 * 78 / 72e6 + (2 * (16 / 2.25e6 + 1e-6) - 11.1 * 78 / 72e6)) * 1e6);

    /* data: frames carry the fake's words; PAIR can tear on Y (crossing 0x00/0xFF), BURST not */
    for (int burst = 0; burst < 2; burst++) {
        tb_t *tb = tb_new();
        tb_cmd(tb, "ODR 3200");
        tb_cmd(tb, "AXIS Y");
        tb_cmd(tb, burst ? "READMODE BURST" : "READMODE PAIR");
        tb_cmd(tb, "STREAM 20000");
        unsigned frames;
        size_t off = count_frames(tb, 17, &frames);
        CHECK_EQ(frames, 20000);
        uint64_t last = tb->vb.sensor.index;
        unsigned clean = 0, torn = 0;
        for (size_t i = 17; i + 3 <= off; i += 3) {
            uint16_t v = (uint16_t)(tb->out[i + 1] | (tb->out[i + 2] << 8));
            int found = 0;
            for (uint64_t k = 1; k <= last && !found; k++)
                found = fake_adxl_word(&tb->vb.sensor, k, 1) == v;
            if (found) clean++;
            else torn++;
        }
        /* the first sample after Measure (index 0) is discarded: never in the stream */
        uint16_t w0 = fake_adxl_word(&tb->vb.sensor, 0, 1);
        CHECK(!(tb->out[18] == (w0 & 0xFF) && tb->out[19] == (w0 >> 8)) ||
              fake_adxl_word(&tb->vb.sensor, 1, 1) == w0);
        if (burst) CHECK_EQ(torn, 0);
        else CHECK(torn > 0);
        CHECK(clean > 19000);
        /* 20000 frames at 3460/s over 3110 updates/s: about 18000 distinct samples */
        CHECK(last > 17000 && last < 19000);
        free(tb);
    }
}

static void test_first_sample_discard(void)
{
    /* loud x noise so consecutive samples differ */
    tb_t *tb = tb_new();
    tb->vb.sensor.density_ug[0] = 20000;
    tb->n = 0;
    tb_send(tb, "ODR 3200\nSTREAM 3\n", 19);
    tb_run(tb);
    /* "OK 3200\r\n" + "OK STREAM 3\r\n" = 9 + 13 bytes, then frames */
    CHECK_EQ(tb->out[22], 0xCC);
    uint16_t first = (uint16_t)(tb->out[23] | (tb->out[24] << 8));
    uint16_t w0 = fake_adxl_word(&tb->vb.sensor, 0, 0), w1 = fake_adxl_word(&tb->vb.sensor, 1, 0);
    CHECK(w0 != w1);
    CHECK_EQ(first, w1); /* the stream starts with the second sample after Measure */
    if (first != w1)
        for (unsigned k = 0; k < 6; k++) printf("  word(%u) = %u\n", k, fake_adxl_word(&tb->vb.sensor, k, 0));
    /* the stream waited for it: t0 >= 1.1 ms + 2 periods after Measure */
    CHECK(tb->vb.fw.t0 - tb->vb.fw.measure_tick >= 1100 + 2 * 321);
    free(tb);

    /* long after Measure no wait: the first frame follows the OK STREAM line at once */
    tb = tb_new();
    tb_cmd(tb, "ODR 0.78");
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 1000000000000ULL); /* 1 s: sample 1 not yet there */
    tb_cmd(tb, "STREAM 2");
    /* sample 1 arrives 1.1 ms + 2 / (0.78125 Hz x 0.972) = 2.635 s after Measure */
    CHECK(tb->vb.fw.t0 - tb->vb.fw.measure_tick >= 2634000);
    CHECK(tb->vb.fw.t0 - tb->vb.fw.measure_tick < 2640000);
    uint64_t before;
    free(tb);
    tb = tb_new();
    tb_cmd(tb, "ODR 25");
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 1000000000000ULL); /* 1 s >> 1.1 ms + 2/25 Hz */
    before = tb->vb.now_ps / 1000000u;
    tb_cmd(tb, "STREAM 2");
    CHECK(tb->vb.fw.t0 - before < 2000); /* only the OK STREAM line (1.3 ms) came first */
    free(tb);
}

static void test_stop_busy_missing(void)
{
    tb_t *tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    for (int i = 0; i < 3000; i++) fw_step(&tb->vb.fw);
    tb_send(tb, "ODR 25\nPING\n\nSTOP x\nSTOP\n", 25);
    tb_run(tb);
    tb->out[tb->n] = 0;
    unsigned frames;
    size_t off = count_frames(tb, 13, &frames);
    CHECK(frames > 100);
    const char *end = (const char *)tb->out + off;
    CHECK(strncmp(end, "END FRAMES=", 11) == 0);
    CHECK_EQ(parse_field(end, "FRAMES="), frames);
    CHECK(strstr(end, "STATUS=STOPPED\r\nERR 104 busy: 3 command(s) ignored during stream\r\n"));
    CHECK_STR(tb_cmd(tb, "ODR?"), "OK 100\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " CMDERR=1 ")); /* one ERR 104 line */
    /* STOP before the first frame (still settling) */
    tb->n = 0;
    tb_send(tb, "ODR 0.10\nSTREAM 5\nSTOP\n", 23);
    tb_run(tb);
    tb->out[tb->n] = 0;
    CHECK(strstr((const char *)tb->out, "OK STREAM 5\r\nEND FRAMES=0 TICKS=0 TICKHZ=1000000 "
                                        "STATUS=STOPPED\r\n"));
    free(tb);

    /* sensor missing: reported, STREAM refused, everything else works */
    tb = calloc(1, sizeof *tb);
    vboard_init(&tb->vb, "host-test", 1, tb_sink, tb);
    tb->vb.sensor.present = 0;
    vboard_boot(&tb->vb);
    CHECK(strstr(tb_cmd(tb, "*IDN?"), ",host-test,DEVID=0x00\r\n"));
    CHECK_STR(tb_cmd(tb, "STREAM 10"), "ERR 105 sensor missing (DEVID=0x00)\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " SENSOR=MISSING DEVID=0x00\r\n"));
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n");
    free(tb);

    /* sensor lost mid-stream: STATUS=ERROR at the next DEVID check */
    tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    for (int i = 0; i < 100; i++) fw_step(&tb->vb.fw);
    tb->vb.sensor.present = 0;
    tb_run(tb);
    tb->out[tb->n] = 0;
    off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, FW_DEVID_CHECK_FRAMES);
    CHECK(strstr((const char *)tb->out + off, "STATUS=ERROR\r\n"));
    free(tb);
}

static void test_baud_switch(void)
{
    tb_t *tb = tb_new();
    CHECK_STR(tb_cmd(tb, "BAUD 103600"), "OK 103597 BRR=0x02B7\r\n");
    CHECK_EQ(tb->vb.brr, 0x02B7);
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n"); /* confirms */
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 3000000000000ULL);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x02B7);
    /* no valid command within 2 s: back to 115200, counted */
    CHECK_STR(tb_cmd(tb, "BAUD 57600"), "OK 57600 BRR=0x04E2\r\n");
    tb_cmd(tb, "FOO"); /* an ERR reply does not confirm */
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 1900000000000ULL);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x04E2);
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 200000000000ULL);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x0271);
    CHECK(strstr(tb_cmd(tb, "STAT?"), " BAUDFB=1 "));
    CHECK(strstr(tb_cmd(tb, "CONF?"), " BAUD=115200 "));
    free(tb);
}

static void test_garbage(void)
{
    /* 200000 random bytes: every reply line is OK/ERR/END; the device still answers */
    tb_t *tb = tb_new();
    uint32_t x = 12345;
    for (int i = 0; i < 200000; i++) {
        x = x * 1103515245u + 12345u;
        uint8_t b = (uint8_t)(x >> 16);
        if ((x >> 8 & 0xFF) < 8) b = '\n';
        tb->n = 0;
        fw_rx_byte(&tb->vb.fw, b);
        fw_step(&tb->vb.fw);
        if (fw_streaming(&tb->vb.fw)) tb_send(tb, "\nSTOP\n", 6);
        tb_run(tb);
    }
    const char *r = tb_cmd(tb, "\nPING");
    size_t rl = strlen(r);
    CHECK(rl >= 9 && strcmp(r + rl - 9, "OK PONG\r\n") == 0);
    free(tb);
}

int main(void)
{
    test_tables();
    test_numbers();
    test_line();
    test_ring();
    test_uart_model();
    test_fake_and_driver();
    test_protocol_basics();
    test_streams();
    test_first_sample_discard();
    test_stop_busy_missing();
    test_baud_switch();
    test_garbage();
    return h_summary();
}
