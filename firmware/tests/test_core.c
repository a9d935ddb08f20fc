/* Host tests of the portable core, the ADXL346 driver and the fake ADXL346 model.
 * Prints "N passed, N failed"; exit status 1 on any failure. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "adxl346.h"
#include "fake_adxl346.h"
#include "fw.h"
#include "fw_clock.h"
#include "fw_line.h"
#include "fw_num.h"
#include "fw_tables.h"
#include "harness.h"
#include "ring.h"
#include "transcript.h"
#include "uart_model.h"
#include "vboard.h"

#define M(x) ((uint64_t)((x) * 1000000.0 + 0.5))

/* ---- test bench: the virtual board with its output captured ----------------------------- */

typedef struct {
    vboard_t vb;
    unsigned char out[1 << 20];
    size_t n;
    tr_t *tr; /**< when set, every transmitted byte also goes through the transcript checker */
} tb_t;

static void tb_sink(void *ctx, uint8_t b)
{
    tb_t *tb = (tb_t *)ctx;
    if (tb->n < sizeof tb->out - 1) tb->out[tb->n++] = b;
    if (tb->tr) tr_feed(tb->tr, b);
}

/** A board set up but not booted (adjust tb->vb first, then vboard_boot). */
static tb_t *tb_alloc(void)
{
    tb_t *tb = calloc(1, sizeof *tb);
    vboard_init(&tb->vb, "host-test", 1, tb_sink, tb);
    return tb;
}

static tb_t *tb_new(void)
{
    tb_t *tb = tb_alloc();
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

/** Run a stream that must end by itself within max_steps (a fault ends it); if it does not,
 *  fail and stop it, so a broken firmware fails fast instead of streaming for ever. */
static void tb_run_for(tb_t *tb, long max_steps)
{
    for (long i = 0; i < max_steps && fw_streaming(&tb->vb.fw); i++) fw_step(&tb->vb.fw);
    CHECK(!fw_streaming(&tb->vb.fw));
    if (fw_streaming(&tb->vb.fw)) {
        tb_send(tb, "\nSTOP\n", 6);
        tb_run(tb);
    }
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
    /* bytes lost before a byte: its line is LOST (before TOO_LONG and BAD_CHAR); the next
     * line is clean again */
    fw_line_feed(&l, 'A');
    fw_line_mark_lost(&l);
    fw_line_feed(&l, 'B');
    fw_line_feed(&l, 0x01);
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_LOST);
    for (int i = 0; i < 70; i++) fw_line_feed(&l, 'y');
    fw_line_mark_lost(&l);
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_LOST); /* a lost LF may have joined two lines */
    fw_line_feed(&l, 'z');
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_READY);
    CHECK_STR(l.buf, "z");
    fw_line_mark_lost(&l); /* right after a completed line: the next line is the lost one */
    fw_line_feed(&l, 'w');
    CHECK_EQ(fw_line_feed(&l, '\n'), FW_LINE_LOST);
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
    /* the byte dropped by the full ring marks the next one stored: bytes were lost before it */
    CHECK(ring_put(&r, 'A'));
    CHECK_EQ(ring_get(&r), 'A' | RING_LOST);
    CHECK(ring_put(&r, 'B'));
    CHECK_EQ(ring_get(&r), 'B');
    for (unsigned i = 0; i < 70000; i++) { /* index wrap-around, marks on every 7th byte */
        if (i % 7 == 3) ring_note_loss(&r);
        ring_put(&r, (uint8_t)i);
        ok &= ring_get(&r) == (int)((i & 0xFF) | (i % 7 == 3 ? RING_LOST : 0));
    }
    CHECK(ok);
    /* a flush discards a loss not yet attached to a byte along with the bytes */
    ring_put(&r, 'C');
    ring_note_loss(&r);
    ring_flush(&r);
    CHECK(ring_put(&r, 'D'));
    CHECK_EQ(ring_get(&r), 'D');
    /* a loss with bytes still queued marks the next byte only */
    ring_put(&r, 'E');
    ring_note_loss(&r);
    ring_put(&r, 'F');
    ring_put(&r, 'G');
    CHECK_EQ(ring_get(&r), 'E');
    CHECK_EQ(ring_get(&r), 'F' | RING_LOST);
    CHECK_EQ(ring_get(&r), 'G');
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

static int rec_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    rec_bus_t *r = (rec_bus_t *)ctx;
    if (r->n < 64) {
        memcpy(r->log[r->n], tx, n);
        r->len[r->n] = n;
        r->n++;
    }
    return fake_adxl_xfer(r->inner, tx, rx, n);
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
                                   "READMODE=PAIR PACING=TC FRAME=PAPER\r\n");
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
    CHECK(strstr(s, " TICKHZ=1000000 RXERR=0 RXOVF=0 CMDERR=0 BAUDFB=0 SENSOR=OK DEVID=0xE6 "
                    "CLK=HSE SPITO=0 TXTO=0 REINIT=0 RESET=POR\r\n"));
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

static uint64_t parse_stat_ticks(const char *s) { return parse_field(s, " TICKS="); }

/** Count frames of len bytes at the start of out; returns the offset of the first non-frame
 *  byte. */
static size_t count_frames_len(const tb_t *tb, size_t off, unsigned *frames, unsigned len)
{
    *frames = 0;
    while (off + len <= tb->n && tb->out[off] == 0xCC) {
        off += len;
        (*frames)++;
    }
    return off;
}

static size_t count_frames(const tb_t *tb, size_t off, unsigned *frames)
{
    return count_frames_len(tb, off, frames, 3);
}

static void test_stream_timing_fmt(const char *pacing, const char *readmode, const char *baud,
                                   double frame_period_us, int checked)
{
    tb_t *tb = tb_new();
    char cmd[40];
    if (checked) CHECK_STR(tb_cmd(tb, "FRAME CHECKED"), "OK CHECKED\r\n");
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
    size_t off = count_frames_len(tb, 16, &frames, checked ? 5u : 3u);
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

static void test_stream_timing(const char *pacing, const char *readmode, const char *baud,
                               double frame_period_us)
{
    test_stream_timing_fmt(pacing, readmode, baud, frame_period_us, 0);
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
    /* checked frames: 5 bytes, read rate = baud / (5 x bit times per byte) */
    test_stream_timing_fmt("TC", "PAIR", "115200", 5 * 11.1 / 115200 * 1e6, 1);
    test_stream_timing_fmt("B2B", "BURST", "57600", 5 * 10.0 / 57600 * 1e6, 1);
    test_stream_timing_fmt("TC", "PAIR", "921600",
                           (5 * 11.1 * 78 / 72e6 + (2 * (16 / 2.25e6 + 1e-6) - 11.1 * 78 / 72e6)) *
                               1e6,
                           1);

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

/* CRC-8/AUTOSAR bit by bit (independent of the core's table). */
static uint8_t ref_crc8(const uint8_t *d, size_t n)
{
    uint8_t c = 0xFF;
    for (size_t i = 0; i < n; i++) {
        c ^= d[i];
        for (int k = 0; k < 8; k++) c = (uint8_t)(c & 0x80 ? (c << 1) ^ 0x2F : c << 1);
    }
    return (uint8_t)(c ^ 0xFF);
}

static void test_frame_checked(void)
{
    /* known answers: the catalogue's check value and the AUTOSAR SWS CRC8H2F examples */
    static const struct {
        const char *hex;
        uint8_t crc;
    } kat[] = {{"313233343536373839", 0xDF}, {"00000000", 0x12}, {"F20183", 0xC2},
               {"0FAA0055", 0xC6},           {"00FF5511", 0x77}, {"332255AABBCCDDEEFF", 0x11},
               {"926B55", 0x33},             {"FFFFFFFF", 0x6C}};
    for (size_t i = 0; i < sizeof kat / sizeof kat[0]; i++) {
        uint8_t buf[16];
        size_t n = strlen(kat[i].hex) / 2;
        for (size_t j = 0; j < n; j++) {
            unsigned v;
            sscanf(kat[i].hex + 2 * j, "%2x", &v);
            buf[j] = (uint8_t)v;
        }
        CHECK_EQ(fw_crc8(buf, n), kat[i].crc);
        CHECK_EQ(ref_crc8(buf, n), kat[i].crc);
    }
    for (unsigned b = 0; b < 256; b++) { /* every table entry, and 2-byte messages */
        uint8_t m[2] = {(uint8_t)b, (uint8_t)(b * 7u + 3u)};
        CHECK_EQ(fw_crc8(m, 1), ref_crc8(m, 1));
        CHECK_EQ(fw_crc8(m, 2), ref_crc8(m, 2));
    }
    uint8_t fr[5], smp[2] = {0x00, 0x20};
    fw_frame_encode_checked(fr, 7, smp);
    CHECK(fr[0] == 0xCC && fr[1] == 7 && fr[2] == 0x00 && fr[3] == 0x20);
    CHECK_EQ(fr[4], ref_crc8(fr + 1, 3));
    /* a single flipped data bit (0x2000 = 8192 received for 0) changes the CRC */
    uint8_t sent[3] = {7, 0x00, 0x00};
    CHECK(ref_crc8(sent, 3) != fr[4]);

    /* the command */
    tb_t *tb = tb_new();
    CHECK_STR(tb_cmd(tb, "FRAME?"), "OK PAPER\r\n");
    CHECK_STR(tb_cmd(tb, "frame checked"), "OK CHECKED\r\n");
    CHECK_STR(tb_cmd(tb, "FRAME?"), "OK CHECKED\r\n");
    CHECK_STR(tb_cmd(tb, "CONF?"), "OK ODR=100 RANGE=2 FULLRES=1 AXIS=X SPI=2250000 BAUD=115200 "
                                   "READMODE=PAIR PACING=TC FRAME=CHECKED\r\n");
    CHECK_STR(tb_cmd(tb, "FRAME CRC"), "ERR 102 frame format not allowed (PAPER CHECKED)\r\n");
    CHECK(strncmp(tb_cmd(tb, "FRAME"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "FRAME PAPER CHECKED"), "ERR 101 ", 8) == 0);
    CHECK(strncmp(tb_cmd(tb, "FRAME? 1"), "ERR 101 ", 8) == 0);
    CHECK_STR(tb_cmd(tb, "FRAME?"), "OK CHECKED\r\n");

    /* 600 checked frames: 0xCC, SEQ = k mod 256 (wraps), the fake's words, a valid CRC */
    tb_cmd(tb, "ODR 3200");
    tb_cmd(tb, "AXIS Z");
    tb_cmd(tb, "READMODE BURST"); /* no torn reads of 1 g = 0x0100 */
    const char *out = tb_cmd(tb, "STREAM 600");
    CHECK(strncmp(out, "OK STREAM 600\r\n", 15) == 0);
    unsigned frames;
    size_t off = count_frames_len(tb, 15, &frames, 5);
    CHECK_EQ(frames, 600);
    CHECK(strncmp((const char *)tb->out + off, "END FRAMES=600 ", 15) == 0);
    unsigned bad_seq = 0, bad_crc = 0, z1g = 0;
    for (unsigned k = 0; k < frames; k++) {
        const uint8_t *f = tb->out + 15 + 5 * k;
        if (f[1] != (uint8_t)k) bad_seq++;
        if (ref_crc8(f + 1, 3) != f[4]) bad_crc++;
        int16_t v = (int16_t)(f[2] | (f[3] << 8));
        if (v > 200 && v < 312) z1g++; /* 1 g = 256 LSB plus noise */
    }
    CHECK_EQ(bad_seq, 0);
    CHECK_EQ(bad_crc, 0);
    CHECK_EQ(z1g, 600);
    /* the next stream starts again at SEQ 0 */
    out = tb_cmd(tb, "STREAM 2");
    CHECK(tb->n >= 13 + 10 && tb->out[13] == 0xCC && tb->out[14] == 0 && tb->out[19] == 1);
    /* *RST: back to PAPER, 3-byte frames */
    CHECK_STR(tb_cmd(tb, "*RST"), "OK\r\n");
    CHECK_STR(tb_cmd(tb, "FRAME?"), "OK PAPER\r\n");
    out = tb_cmd(tb, "STREAM 4");
    off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, 4);
    CHECK(strncmp((const char *)tb->out + off, "END FRAMES=4 ", 13) == 0);
    free(tb);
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
    CHECK(strstr(tb_cmd(tb, "STAT?"), " SENSOR=MISSING DEVID=0x00 CLK=HSE "));
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n");
    free(tb);

    /* sensor lost mid-stream: STATUS=ERROR at the next DEVID check, at most
     * FW_SENSOR_CHECK_US later (115200 baud, TC: 289.0625 us per frame) */
    tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    for (int i = 0; i < 100000 && tb->vb.fw.stream_sent < 10; i++) fw_step(&tb->vb.fw);
    uint32_t sent = tb->vb.fw.stream_sent;
    tb->vb.sensor.present = 0;
    tb_run_for(tb, 100000);
    tb->out[tb->n] = 0;
    off = count_frames(tb, 13, &frames);
    CHECK(frames > sent && frames <= sent + FW_SENSOR_CHECK_US / 289 + 1);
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

/* ---- time arithmetic near the 32-bit millisecond wrap ----------------------------------- */

static void test_clock_wrap(void)
{
    CHECK_EQ(fw_ms_elapsed(0x00000010u, 0xFFFFFFF0u), 0x20);
    CHECK_EQ(fw_ms_elapsed(5, 5), 0);
    CHECK(!fw_ms_expired(0x00000004u, 0xFFFFFFFEu, 6)); /* 6 ms across the wrap: not yet */
    CHECK(fw_ms_expired(0x00000005u, 0xFFFFFFFEu, 6));
    CHECK(!fw_ms_expired(0xFFFFFFFEu, 0xFFFFFFFEu, 0));
    /* microseconds from (wraps, ms): monotonic across the wrap, 0 at the start count */
    const uint32_t start = 0xFFFFFFFFu - 999u;
    CHECK_EQ(fw_clock_micros(0, start, start, 0), 0);
    CHECK_EQ(fw_clock_micros(0, 0xFFFFFFFFu, start, 999), 999999);
    CHECK_EQ(fw_clock_micros(1, 0, start, 0), 1000000);
    CHECK_EQ(fw_clock_micros(1, 1, start, 5), 1001005);
    CHECK_EQ(fw_clock_micros(2, 7, 0, 0), (2ULL << 32) * 1000 + 7000);

    /* the core on a board whose ms counter wraps 1.5 s after boot: TICKS, the baud fallback
     * and a stream's TICKS across the wrap behave as without the wrap */
    static const uint64_t S = 1000000000000ULL; /* 1 s in ps */
    for (int wrap = 0; wrap < 2; wrap++) {
        tb_t *tb = tb_alloc();
        if (wrap) tb->vb.ms_start = 0xFFFFFFFFu - 1499u;
        vboard_boot(&tb->vb);
        vboard_idle_until(&tb->vb, S); /* t = 1 s */
        uint64_t t1 = parse_stat_ticks(tb_cmd(tb, "STAT?"));
        CHECK(t1 >= 1000000 && t1 < 1010000);
        CHECK_STR(tb_cmd(tb, "BAUD 57600"), "OK 57600 BRR=0x04E2\r\n");
        vboard_idle_until(&tb->vb, tb->vb.now_ps + 19 * S / 10); /* 1.9 s later: past the wrap */
        fw_step(&tb->vb.fw);
        CHECK_EQ(tb->vb.brr, 0x04E2); /* not yet */
        CHECK_EQ(tb->vb.fw.baudfb, 0);
        vboard_idle_until(&tb->vb, tb->vb.now_ps + 2 * S / 10);
        fw_step(&tb->vb.fw);
        CHECK_EQ(tb->vb.brr, 0x0271); /* 2.1 s: fallen back to 115200 */
        uint64_t t2 = parse_stat_ticks(tb_cmd(tb, "STAT?"));
        CHECK(t2 > t1 + 2100000 && t2 < t1 + 2150000);
        free(tb);
        /* a stream that starts 0.1 s before the wrap */
        tb = tb_alloc();
        if (wrap) tb->vb.ms_start = 0xFFFFFFFFu - 1499u;
        vboard_boot(&tb->vb);
        vboard_idle_until(&tb->vb, 14 * S / 10);
        tb_cmd(tb, "ODR 3200");
        const char *out = tb_cmd(tb, "STREAM 2000");
        CHECK(strncmp(out, "OK STREAM 2000\r\n", 16) == 0);
        unsigned frames;
        size_t off = count_frames(tb, 16, &frames);
        CHECK_EQ(frames, 2000);
        uint64_t ticks = parse_field((const char *)tb->out + off, "TICKS=");
        /* 2000 x 33.3 bit times at 115200 baud = 578125 us */
        CHECK(ticks > 577500 && ticks < 578800);
        CHECK(tb->vb.fw.t0 < 1500000 && tb->vb.fw.t_next > 1500000); /* it did cross */
        free(tb);
    }
}

/* ---- sensor (re)initialisation and the read-back --------------------------------------- */

/** Mean of the frames' 16-bit values in out[off..off+3n). */
static double frames_mean(const tb_t *tb, size_t off, unsigned n)
{
    double sum = 0;
    for (unsigned i = 0; i < n; i++)
        sum += (int16_t)(tb->out[off + 3 * i + 1] | (tb->out[off + 3 * i + 2] << 8));
    return n ? sum / n : 0;
}

static void test_sensor_reinit(void)
{
    /* absent at boot, plugged in later (it powers up in standby with its reset values):
     * the first probe that sees DEVID again configures it */
    tb_t *tb = tb_alloc();
    tb->vb.sensor.present = 0;
    vboard_boot(&tb->vb);
    CHECK(strstr(tb_cmd(tb, "*IDN?"), "DEVID=0x00\r\n"));
    tb->vb.sensor.present = 1;
    fake_adxl_power_on(&tb->vb.sensor);
    CHECK(strstr(tb_cmd(tb, "*IDN?"), "DEVID=0xE6\r\n"));
    CHECK_STR(tb_cmd(tb, "REG? 0x2D"), "OK 0x08\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x0A\r\n");
    CHECK_STR(tb_cmd(tb, "REG? 0x31"), "OK 0x08\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
    tb_cmd(tb, "AXIS Z");
    const char *out = tb_cmd(tb, "STREAM 5");
    CHECK(strncmp(out, "OK STREAM 5\r\n", 13) == 0);
    unsigned frames;
    size_t off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, 5);
    CHECK(strstr((const char *)tb->out + off, "STATUS=DONE\r\n"));
    double z = frames_mean(tb, 13, 5);
    CHECK(z > 230 && z < 282); /* 1 g, not a standby sensor's 0x0000 */
    free(tb);

    /* same, with STREAM as the first command after the sensor appeared */
    tb = tb_alloc();
    tb->vb.sensor.present = 0;
    vboard_boot(&tb->vb);
    tb_cmd(tb, "AXIS Z");
    CHECK_STR(tb_cmd(tb, "STREAM 5"), "ERR 105 sensor missing (DEVID=0x00)\r\n");
    tb->vb.sensor.present = 1;
    fake_adxl_power_on(&tb->vb.sensor);
    tb_cmd(tb, "STREAM 5");
    off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, 5);
    CHECK(frames_mean(tb, 13, 5) > 230);
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
    free(tb);

    /* a brown-out between commands (DEVID never read bad): STREAM reads the configuration
     * back, finds the reset values and initialises the sensor again */
    tb = tb_new();
    tb_cmd(tb, "AXIS Z");
    tb_cmd(tb, "ODR 800");
    fake_adxl_power_on(&tb->vb.sensor);
    tb_cmd(tb, "STREAM 5");
    off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, 5);
    CHECK(strstr((const char *)tb->out + off, "STATUS=DONE\r\n"));
    CHECK(frames_mean(tb, 13, 5) > 230);
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x0D\r\n"); /* the firmware's ODR, not the reset 100 Hz */
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
    free(tb);

    /* a brown-out during a stream: the periodic check reads BW_RATE/POWER_CTL/DATA_FORMAT
     * back and ends the stream with STATUS=ERROR; the next STREAM re-initialises */
    tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    for (int i = 0; i < 100000 && tb->vb.fw.stream_sent < 10; i++) fw_step(&tb->vb.fw);
    uint32_t sent = tb->vb.fw.stream_sent;
    fake_adxl_power_on(&tb->vb.sensor);
    tb_run_for(tb, 100000);
    tb->out[tb->n] = 0;
    off = count_frames(tb, 13, &frames);
    CHECK(frames > sent && frames <= sent + FW_SENSOR_CHECK_US / 289 + 1);
    CHECK(strstr((const char *)tb->out + off, "STATUS=ERROR\r\n"));
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=0 ")); /* never re-initialised mid-stream */
    tb_cmd(tb, "STREAM 5");
    off = count_frames(tb, 13, &frames);
    CHECK_EQ(frames, 5);
    CHECK(strstr((const char *)tb->out + off, "STATUS=DONE\r\n"));
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
    free(tb);

    /* the check compares with what was written last: a hand-written BW_RATE is kept */
    tb = tb_new();
    CHECK_STR(tb_cmd(tb, "REG 0x2C 0x0F"), "OK\r\n");
    tb->n = 0;
    tb_send(tb, "STREAM 4200\n", 12);
    tb_run(tb);
    tb->out[tb->n] = 0;
    off = count_frames(tb, 16, &frames);
    CHECK_EQ(frames, 4200); /* past ~30 mid-stream checks (one every 40 ms, 289 us a frame) */
    CHECK(strstr((const char *)tb->out + off, "STATUS=DONE\r\n"));
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x0F\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=0 "));
    free(tb);

    /* a sensor that answers DEVID but does not keep what is written: ERR 105, no frames */
    tb = tb_new();
    tb->vb.sensor.frozen = 1;
    fake_adxl_power_on(&tb->vb.sensor);
    CHECK_STR(tb_cmd(tb, "STREAM 5"), "ERR 105 sensor does not keep its configuration\r\n");
    free(tb);
}

/** The datasheet reset values of the writable registers (ADXL346 Table 19): 0x00, except
 *  BW_RATE 0x0A and ORIENT_CONF 0x25; written here independently of adxl346.c. */
static const uint8_t writable_regs[] = {0x1D, 0x1E, 0x1F, 0x20, 0x21, 0x22, 0x23, 0x24, 0x25,
                                        0x26, 0x27, 0x28, 0x29, 0x2A, 0x2C, 0x2D, 0x2E, 0x2F,
                                        0x31, 0x38, 0x3B};

static int is_writable(unsigned r)
{
    for (size_t i = 0; i < sizeof writable_regs; i++)
        if (writable_regs[i] == r) return 1;
    return 0;
}

static void test_register_defaults_and_rules(void)
{
    tb_t *tb = tb_new();
    /* REG writes exactly the writable registers; the others are ERR 102 and untouched */
    for (unsigned r = 0; r < 0x40; r++) {
        char line[24];
        uint8_t before = tb->vb.sensor.reg[r];
        snprintf(line, sizeof line, "REG 0x%02X 0x%02X", r, r == 0x2D ? 0x08 : 0x5A);
        const char *got = tb_cmd(tb, line);
        if (is_writable(r)) {
            if (strcmp(got, "OK\r\n") != 0) printf("  REG 0x%02X: %s", r, got);
            CHECK_STR(got, "OK\r\n");
        } else {
            if (strncmp(got, "ERR 102 ", 8) != 0) printf("  REG 0x%02X: %s", r, got);
            CHECK(strncmp(got, "ERR 102 ", 8) == 0);
            CHECK_EQ(tb->vb.sensor.reg[r], before);
        }
    }
    CHECK(strstr(tb_cmd(tb, "STAT?"), " CMDERR=43 ")); /* 64 - 21 writable */
    /* *RST: every writable register back to its reset value, then the configuration */
    CHECK_STR(tb_cmd(tb, "*RST"), "OK\r\n");
    for (size_t i = 0; i < sizeof writable_regs; i++) {
        unsigned r = writable_regs[i];
        unsigned want = r == 0x3B ? 0x25 : 0x00;
        if (r == 0x2C) want = 0x0A;       /* BW_RATE: ODR 100 Hz (also its reset value) */
        if (r == 0x2D) want = 0x08;       /* POWER_CTL: Measure */
        if (r == 0x31) want = 0x08;       /* DATA_FORMAT: FULL_RES, 2 g */
        CHECK_EQ(tb->vb.sensor.reg[r], want);
    }
    CHECK_EQ(tb->vb.sensor.reg[0x00], 0xE6);
    free(tb);

    /* power-up: the same, in a fixed order: DEVID, standby, INT_ENABLE first, the rest */
    static fake_adxl_t *shadow;
    tb = tb_alloc();
    for (unsigned r = 0x1D; r < 0x3C; r++) tb->vb.sensor.reg[r] = 0xA5; /* not the reset values */
    shadow = &tb->vb.sensor;
    vboard_boot(&tb->vb);
    for (size_t i = 0; i < sizeof writable_regs; i++) {
        unsigned r = writable_regs[i];
        if (r == 0x2C || r == 0x2D || r == 0x31) continue;
        CHECK_EQ(shadow->reg[r], r == 0x3B ? 0x25 : 0x00);
    }
    CHECK_EQ(tb->vb.spi_xfers, 1 + 1 + 18 + 5); /* probe, standby, 18 defaults, configuration */
    free(tb);
}

/* ---- bounded waits: SPI and TX timeouts end streams, are answered and counted ---------- */

/** Step a stream until at least n bytes have been transmitted (bounded). */
static void tb_step_until(tb_t *tb, size_t n)
{
    for (long i = 0; i < 1000000L && tb->n < n && fw_streaming(&tb->vb.fw); i++)
        fw_step(&tb->vb.fw);
}

static void test_timeouts(void)
{
    /* an SPI transaction timing out mid-stream: STATUS=ERROR, counted in SPITO */
    tb_t *tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    tb_step_until(tb, 13 + 3 * 150);
    tb->vb.spi_fail = 1;
    tb_run_for(tb, 1000);
    tb->out[tb->n] = 0;
    unsigned frames;
    size_t off = count_frames(tb, 13, &frames);
    CHECK(frames >= 150 && frames <= 151);
    CHECK(strncmp((const char *)tb->out + off, "END FRAMES=", 11) == 0);
    CHECK(strstr((const char *)tb->out + off, "STATUS=ERROR\r\n"));
    CHECK(strstr(tb_cmd(tb, "STAT?"), " SPITO=1 TXTO=0 "));
    /* commands whose transaction times out: ERR 105, never a stale value */
    tb->vb.spi_fail = 1;
    CHECK_STR(tb_cmd(tb, "REG? 0x2D"), "ERR 105 sensor not answering (SPI timeout)\r\n");
    tb->vb.spi_fail = 1;
    CHECK_STR(tb_cmd(tb, "REG 0x1E 0x01"), "ERR 105 sensor not answering (SPI timeout)\r\n");
    tb->vb.spi_delay = 2;
    tb->vb.spi_fail = 1;
    CHECK_STR(tb_cmd(tb, "ODR 25"), "ERR 105 sensor not answering (SPI timeout)\r\n");
    CHECK_STR(tb_cmd(tb, "ODR?"), "OK 25\r\n"); /* kept, applied at the next initialisation */
    tb->vb.spi_fail = 1;
    CHECK_STR(tb_cmd(tb, "STREAM 5"), "ERR 105 sensor not answering (SPI timeout)\r\n");
    tb->vb.spi_div_fail = 1;
    CHECK_STR(tb_cmd(tb, "SPI 1000000"), "ERR 105 sensor not answering (SPI timeout)\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " SPITO=6 "));
    CHECK_STR(tb_cmd(tb, "REG? 0x2D"), "OK 0x08\r\n"); /* the bus works again */
    free(tb);

    /* an SPI timeout while settling (DATA_READY polling) ends the stream too */
    tb = tb_new();
    tb_cmd(tb, "ODR 0.10");
    tb->n = 0;
    tb_send(tb, "STREAM 5\n", 9);
    for (int i = 0; i < 50; i++) fw_step(&tb->vb.fw);
    tb->vb.spi_fail = 1;
    tb_run_for(tb, 1000);
    tb->out[tb->n] = 0;
    CHECK(strstr((const char *)tb->out, "OK STREAM 5\r\nEND FRAMES=0 TICKS=0 TICKHZ=1000000 "
                                        "STATUS=ERROR\r\n"));
    free(tb);

    /* a TX wait timing out mid-frame: nothing more is written over the pending byte, the
     * stream ends with STATUS=ERROR and FRAMES counts the frames written whole */
    for (unsigned k = 0; k < 3; k++) {
        tb = tb_new();
        tb->n = 0;
        tb_send(tb, "STREAM 0\n", 9);
        tb_step_until(tb, 13 + 3 * 20); /* the 13-byte reply and 20 frames */
        size_t before = tb->n;
        CHECK_EQ((before - 13) % 3, 0);
        tb->vb.tx_delay = k; /* the wait after byte k+1 of the next frame fails */
        tb->vb.tx_fail = 1;
        tb_run_for(tb, 1000);
        tb->out[tb->n] = 0;
        unsigned whole = (unsigned)((before - 13) / 3) + (k == 2);
        const char *end = 0; /* frames hold 0x00 bytes: search the bytes, not a C string */
        for (size_t i = before; i + 11 <= tb->n && !end; i++)
            if (memcmp(tb->out + i, "END FRAMES=", 11) == 0) end = (const char *)tb->out + i;
        CHECK(end != 0);
        if (end) {
            CHECK_EQ(parse_field(end, "FRAMES="), whole);
            CHECK_EQ((size_t)(end - (const char *)tb->out), 13 + 3 * whole + (k < 2 ? k + 1 : 0));
            CHECK(strstr(end, "STATUS=ERROR\r\n"));
        }
        CHECK(strstr(tb_cmd(tb, "STAT?"), " TXTO=1 "));
        free(tb);
    }

    /* a TX wait timing out in a reply: that line is dropped (once, not byte by byte), the
     * next reply is whole */
    tb = tb_new();
    tb->vb.tx_fail = 1;
    uint64_t t0 = tb->vb.now_ps;
    CHECK_STR(tb_cmd(tb, "PING"), "");
    CHECK(tb->vb.now_ps - t0 < 2 * VBOARD_TX_TIMEOUT_PS); /* one timeout, not 9 */
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " TXTO=1 "));
    tb->vb.tx_delay = 3;
    tb->vb.tx_fail = 1;
    CHECK_STR(tb_cmd(tb, "PING"), "OK "); /* cut after the 3rd byte */
    CHECK_STR(tb_cmd(tb, "PING"), "OK PONG\r\n");
    free(tb);
}

/* ---- baud switch: the TC wait before BRR, input discarded at the switch and fallback --- */

static void tb_rx(tb_t *tb, const char *s) { vboard_rx(&tb->vb, (const uint8_t *)s, strlen(s)); }

/** Feed s through the ring, run the main loop's drain and the scheduler; the output. */
static const char *tb_rx_poll(tb_t *tb, const char *s)
{
    tb->n = 0;
    tb_rx(tb, s);
    vboard_poll(&tb->vb);
    tb_run(tb);
    tb->out[tb->n] = 0;
    return (const char *)tb->out;
}

static void test_baud_switch_details(void)
{
    static const uint64_t S = 1000000000000ULL;
    /* BRR changes only once the reply has left the shift register (the core's TC wait):
     * at 1200 baud the reply takes 180 ms */
    tb_t *tb = tb_new();
    CHECK_STR(tb_cmd(tb, "BAUD 1200"), "OK 1200 BRR=0xEA60\r\n");
    CHECK_EQ(tb->vb.brr_while_busy, 0);
    CHECK_STR(tb_cmd(tb, "BAUD 921600"), "OK 923077 BRR=0x004E\r\n");
    CHECK_EQ(tb->vb.brr_while_busy, 0);
    CHECK(tb->vb.now_ps >= tb->vb.uart.line_end_ps);
    free(tb);

    /* bytes received at the old rate after BAUD (still in the ring at the switch) are
     * discarded with the line: "PI" + "NG" is not PING */
    tb = tb_new();
    CHECK_STR(tb_rx_poll(tb, "BAUD 57600\nPI"), "OK 57600 BRR=0x04E2\r\n");
    CHECK_STR(tb_rx_poll(tb, "NG\n"), "ERR 100 unknown command\r\n");
    CHECK_STR(tb_rx_poll(tb, "PING\n"), "OK PONG\r\n");
    free(tb);

    /* at the fallback, a partial line received at the wrong rate is dropped: whether the
     * main loop already fed it to the line assembler ... */
    tb = tb_new();
    CHECK_STR(tb_rx_poll(tb, "BAUD 57600\n"), "OK 57600 BRR=0x04E2\r\n");
    CHECK_STR(tb_rx_poll(tb, "\x7f\x13x"), "");
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 21 * S / 10);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x0271);
    CHECK_STR(tb_rx_poll(tb, "PING\n"), "OK PONG\r\n");
    CHECK_EQ(tb->vb.brr_while_busy, 0);
    free(tb);
    /* ... or it is still in the receive ring */
    tb = tb_new();
    CHECK_STR(tb_rx_poll(tb, "BAUD 57600\n"), "OK 57600 BRR=0x04E2\r\n");
    tb_rx(tb, "xy");
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 21 * S / 10);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x0271);
    CHECK_STR(tb_rx_poll(tb, "PING\n"), "OK PONG\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " BAUDFB=1 "));
    free(tb);
}

/* ---- watchdog budget: no reply line blocks the main loop longer than the IWDG allows ---- */

static void test_longest_reply(void)
{
    /* STAT? with every counter at its maximum and ten years of uptime: at 1200 baud (the
     * slowest allowed, 10 bit times per character) it must leave the main loop well inside
     * the IWDG's shortest period (2.0 s at the LSI's 60 kHz maximum, board.h) */
    tb_t *tb = tb_alloc();
    tb->vb.sensor.present = 0;
    vboard_boot(&tb->vb);
    fw_t *fw = &tb->vb.fw;
    fw->frames_total = fw->cmderr = fw->baudfb = fw->txto = fw->reinit = 0xFFFFFFFFu;
    fw->rxerr = fw->rxovf = fw->adxl.bus_errors = 0xFFFFFFFFu;
    tb->vb.port.reset_cause = "IWDG";
    vboard_idle_until(&tb->vb, 10ULL * 365 * 86400 * 1000000000000ULL);
    size_t len = strlen(tb_cmd(tb, "STAT?"));
    CHECK(len > 200);
    CHECK(len * 10.0 / 1200 < 1.9);
    if (len * 10.0 / 1200 >= 1.9) printf("  STAT? is %zu characters\n", len);
    free(tb);
}

/* ---- garbage in: the transcript stays well-formed and every command line is answered --- */

typedef struct {
    size_t len;
    int bad, nonblank;
    uint64_t expected; /* command lines that must get exactly one reply */
} shadow_line_t;

static void garbage_feed(tb_t *tb, shadow_line_t *sh, uint8_t b)
{
    int idle = !fw_streaming(&tb->vb.fw);
    uint32_t fb = tb->vb.fw.baudfb;
    if (b == '\n') {
        if (idle && (sh->bad || sh->len > FW_LINE_MAX || sh->nonblank)) sh->expected++;
        sh->len = 0;
        sh->bad = sh->nonblank = 0;
    } else if (b != '\r') {
        sh->len++;
        if (sh->len <= FW_LINE_MAX) {
            if (!((b >= 0x20 && b <= 0x7E) || b == '\t')) sh->bad = 1;
            if (b != ' ' && b != '\t') sh->nonblank = 1;
        }
    }
    fw_rx_byte(&tb->vb.fw, b);
    if (tb->vb.fw.baudfb != fb) sh->len = 0; /* cannot happen without time passing idle */
}

static void test_garbage(void)
{
    /* 200000 bytes: random bytes mixed with command words (so streams, STOPs, busy lines,
     * baud switches and configuration changes happen). Checked: every transmitted byte
     * forms OK/ERR/END lines and whole frames (transcript.h); every command line received
     * while idle gets exactly one reply line; STAT? CMDERR equals the ERR lines seen and
     * FRAMES the frames seen; the device still answers PING. */
    static const char *const words[] = {
        "PING",     "STAT?",     "CONF?",        "ODR 3200",  "ODR 12.5",   "STREAM 3",
        "STREAM 0", "STOP",      "*RST",         "REG? 0x2D", "REG 0x1E 5", "REG 0x30 1",
        "AXIS Z",   "BAUD 57600", "READMODE BURST", "PACING B2B", "*IDN?",   "FULLRES 0",
        " ",        "\t",        "\r",           "SPI 1e6",   "RANGE 16",   "ODR?",
        "FRAME CHECKED", "FRAME PAPER"};
    static tr_t tr;
    tr_init(&tr);
    shadow_line_t sh = {0, 0, 0, 0};
    tb_t *tb = tb_new();
    tb->tr = &tr;
    tr.frame_fmt = &tb->vb.fw.frame_fmt; /* 3- or 5-byte frames, as configured */
    uint32_t x = 12345;
    int streaming_for = 0;
    for (int i = 0; i < 200000; i++) {
        x = x * 1103515245u + 12345u;
        tb->n = 0;
        if ((x >> 24) < 80) {
            const char *w = words[(x >> 8) % (sizeof words / sizeof words[0])];
            while (*w) garbage_feed(tb, &sh, (uint8_t)*w++);
            if ((x >> 4) & 1) garbage_feed(tb, &sh, '\n');
        } else {
            uint8_t b = (uint8_t)(x >> 16);
            if ((x >> 8 & 0xFF) < 24) b = '\n';
            garbage_feed(tb, &sh, b);
        }
        /* a few scheduler steps per byte: bytes also arrive while settling and streaming */
        for (int k = 0; k < (int)((x >> 12) & 15) + 1; k++) fw_step(&tb->vb.fw);
        streaming_for = fw_streaming(&tb->vb.fw) ? streaming_for + 1 : 0;
        if (streaming_for > 300) { /* STREAM 0, or a slow settle: stop it */
            garbage_feed(tb, &sh, '\n');
            static const char stop[] = "STOP\n";
            for (const char *c = stop; *c; c++) garbage_feed(tb, &sh, (uint8_t)*c);
            tb_run(tb);
            streaming_for = 0;
        }
    }
    if (fw_streaming(&tb->vb.fw)) { /* a STREAM 0 may still run: stop it as above */
        garbage_feed(tb, &sh, '\n');
        static const char stop_end[] = "STOP\n";
        for (const char *c = stop_end; *c; c++) garbage_feed(tb, &sh, (uint8_t)*c);
    }
    tb_run(tb);
    garbage_feed(tb, &sh, '\n');
    unsigned err_before = tr.err_lines;
    uint64_t frames_before = tr.frames_total;
    const char *msg = "STAT?\n";
    while (*msg) garbage_feed(tb, &sh, (uint8_t)*msg++);
    tb_run(tb);
    CHECK_EQ(tr.bad, 0);
    if (tr.bad) printf("  transcript: %s\n", tr.why);
    CHECK_EQ(tr.last_cmderr, err_before);
    CHECK_EQ(tr.last_frames, frames_before);
    CHECK_EQ(sh.expected, tr.ok_lines + tr.err_lines - tr.busy_lines);
    CHECK(tr.end_lines > 300 && tr.busy_lines > 100 && tr.done > 100 && tr.stopped > 100);
    CHECK(tr.err_lines > 10000 && tr.ok_lines > 3000 && tr.frames_total > 10000);
    if (h_failed) printf("  garbage: lines %u ok %u err %u busy %u end %u (done %u stopped %u "
                         "error %u) frames %llu expected %llu\n",
                         tr.lines, tr.ok_lines, tr.err_lines, tr.busy_lines, tr.end_lines,
                         tr.done, tr.stopped, tr.error, (unsigned long long)tr.frames_total,
                         (unsigned long long)sh.expected);
    tb->tr = 0;
    const char *r = tb_cmd(tb, "\nPING");
    size_t rl = strlen(r);
    CHECK(rl >= 9 && strcmp(r + rl - 9, "OK PONG\r\n") == 0);
    free(tb);
}

typedef struct {
    const char *name;
    void (*fn)(void);
} test_t;

/** Whether the output (binary frames included) contains text. */
static int out_has(const tb_t *tb, const char *text)
{
    size_t n = strlen(text);
    for (size_t i = 0; i + n <= tb->n; i++)
        if (memcmp(tb->out + i, text, n) == 0) return 1;
    return 0;
}

/* ---- receive overrun: a line that lost bytes is rejected, never run changed ------------- */

static void test_rx_overrun(void)
{
    /* "BAUD 115200" with its '1' lost in an overrun must not become BAUD 15200 */
    tb_t *tb = tb_new();
    tb_rx(tb, "BAUD ");
    vboard_rx_overrun(&tb->vb);
    CHECK_STR(tb_rx_poll(tb, "15200\n"), "ERR 106 line lost bytes (receive overrun)\r\n");
    CHECK_EQ(tb->vb.brr, 0x0271);
    CHECK_STR(tb_rx_poll(tb, "PING\n"), "OK PONG\r\n"); /* the next line is clean */
    /* a lost LF joins two lines: one ERR 106, neither command runs */
    tb_rx(tb, "ODR 800");
    vboard_rx_overrun(&tb->vb);
    CHECK_STR(tb_rx_poll(tb, "ODR 25\n"), "ERR 106 line lost bytes (receive overrun)\r\n");
    CHECK_STR(tb_cmd(tb, "ODR?"), "OK 100\r\n");
    /* lost right before the LF: the line it ends is rejected */
    tb_rx(tb, "RANGE 16");
    vboard_rx_overrun(&tb->vb);
    CHECK_STR(tb_rx_poll(tb, "\n"), "ERR 106 line lost bytes (receive overrun)\r\n");
    CHECK_STR(tb_cmd(tb, "RANGE?"), "OK 2\r\n");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " CMDERR=3 "));
    /* during a stream a lost line is not STOP: ignored and counted for ERR 104 */
    tb->n = 0;
    tb_rx(tb, "STREAM 0\n");
    vboard_poll(&tb->vb);
    for (int i = 0; i < 2000; i++) fw_step(&tb->vb.fw);
    tb_rx(tb, "ST");
    vboard_rx_overrun(&tb->vb);
    tb_rx(tb, "OP\n");
    vboard_poll(&tb->vb);
    for (int i = 0; i < 200; i++) fw_step(&tb->vb.fw);
    CHECK(fw_streaming(&tb->vb.fw));
    tb_rx(tb, "STOP\n");
    vboard_poll(&tb->vb);
    tb_run(tb);
    tb->out[tb->n] = 0;
    CHECK(out_has(tb, "STATUS=STOPPED\r\nERR 104 busy: 1 command(s)"));
    free(tb);
}

/* ---- the mid-stream sensor check: every register compared, the window bounded in time --- */

/** Run a stream on tb until the check ends it (or max_steps); 1 when it ended STATUS=ERROR. */
static int stream_ends_in_error(tb_t *tb, long max_steps)
{
    tb_run_for(tb, max_steps);
    return out_has(tb, "STATUS=ERROR\r\n");
}

static void test_sensor_check_registers(void)
{
    /* each of the three read-back registers on its own, changed behind the firmware's back
     * (the others intact): the mid-stream check ends the stream, and STREAM re-initialises */
    static const struct {
        uint8_t reg, value;
    } pokes[] = {{0x2C, 0x0A}, {0x2C, 0x1F}, {0x2D, 0x00}, {0x2D, 0x28}, {0x31, 0x00}, {0x31, 0x0B}};
    for (size_t i = 0; i < sizeof pokes / sizeof pokes[0]; i++) {
        tb_t *tb = tb_new();
        tb_cmd(tb, "ODR 3200");
        tb_cmd(tb, "BAUD 921600");
        tb_cmd(tb, "PING");
        tb->n = 0;
        tb_send(tb, "STREAM 0\n", 9);
        for (int k = 0; k < 500; k++) fw_step(&tb->vb.fw);
        tb->vb.sensor.reg[pokes[i].reg] = pokes[i].value;
        CHECK(stream_ends_in_error(tb, 200000));
        /* at STREAM: the same compare, answered by initialising again */
        tb->vb.sensor.reg[pokes[i].reg] = pokes[i].value;
        const char *out = tb_cmd(tb, "STREAM 3");
        CHECK(strncmp(out, "OK STREAM 3\r\n", 13) == 0);
        CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
        free(tb);
    }
    /* reserved bits (outside the masks 0x1F, 0x3F, 0xEF) do not end a stream */
    tb_t *tb = tb_new();
    tb->n = 0;
    tb_send(tb, "STREAM 400\n", 11);
    for (int k = 0; k < 50; k++) fw_step(&tb->vb.fw);
    tb->vb.sensor.reg[0x2C] |= 0x20;
    tb->vb.sensor.reg[0x31] |= 0x10;
    tb_run(tb);
    CHECK(out_has(tb, "END FRAMES=400 "));
    CHECK(out_has(tb, "STATUS=DONE\r\n"));
    free(tb);
}

/** One trial: a brown-out t_reset_ps after the first frame of a stream of the given
 *  configuration; returns the time from the reset until the firmware noticed it (the end of
 *  the scheduler step in which the stream's error was set: an upper bound), ps, and the frames
 *  sent in between. */
static uint64_t reset_window(const char *const *cmds, uint64_t t_reset_ps, unsigned *bad)
{
    tb_t *tb = tb_new();
    for (; *cmds; cmds++) tb_cmd(tb, *cmds);
    tb->n = 0;
    tb_send(tb, "STREAM 0\n", 9);
    while (tb->vb.fw.state != FW_STREAM_RUN) fw_step(&tb->vb.fw); /* past the settling */
    t_reset_ps += tb->vb.now_ps;
    while (tb->vb.now_ps < t_reset_ps && fw_streaming(&tb->vb.fw)) fw_step(&tb->vb.fw);
    uint32_t sent = tb->vb.fw.stream_sent;
    uint64_t t0 = tb->vb.now_ps;
    fake_adxl_power_on(&tb->vb.sensor);
    for (long i = 0; i < 10000000L && !tb->vb.fw.stream_error; i++) fw_step(&tb->vb.fw);
    uint64_t window = tb->vb.fw.stream_error ? tb->vb.now_ps - t0 : UINT64_MAX;
    *bad = tb->vb.fw.stream_sent - sent;
    tb_run(tb);
    free(tb);
    return window;
}

static void test_sensor_check_window(void)
{
    /* the slowest (1200 baud, checked frames: 46 ms a frame) to the fastest (921600 baud, 36 us,
     * slow SPI so the check itself is exposed) frame rates, both pacings: a reset anywhere in
     * two check intervals is seen within 50 ms, and the sweep reaches the worst case */
    static const char *const slow[] = {"FRAME CHECKED", "BAUD 1200", "PING", "ODR 25", 0};
    static const char *const paper[] = {"ODR 3200", 0};
    static const char *const b2b[] = {"PACING B2B", "ODR 3200", "BAUD 230400", "PING", 0};
    static const char *const fast[] = {"ODR 3200", "SPI 281250", "BAUD 921600", "PING", 0};
    static const char *const *const configs[] = {slow, paper, b2b, fast};
    static const uint64_t MS = 1000000000ULL;
    for (size_t c = 0; c < sizeof configs / sizeof configs[0]; c++) {
        uint64_t worst = 0, longest_ok = 1;
        unsigned bad_max = 0;
        for (int i = 0; i < 64; i++) {
            unsigned bad;
            uint64_t w = reset_window(configs[c], 10 * MS + (uint64_t)i * 80 * MS / 64, &bad);
            if (getenv("WINDOW_DEBUG")) printf("c%zu i%d w %.3f ms bad %u\n", c, i, w / 1e9, bad);
            if (w == UINT64_MAX) longest_ok = 0;
            else if (w > worst) worst = w;
            if (bad > bad_max) bad_max = bad;
        }
        CHECK(longest_ok);
        if (worst > 50 * MS || worst < 25 * MS)
            printf("  config %zu: worst window %.2f ms, %u frames\n", c, worst / 1e9, bad_max);
        CHECK(worst <= 50 * MS);
        CHECK(worst >= 25 * MS); /* the sweep found the slots just after a check */
    }
    /* the check slots themselves: consecutive checks start at most FW_SENSOR_CHECK_US apart
     * (the slot that would overshoot is the check slot), and not much more often */
    for (size_t c = 1; c < sizeof configs / sizeof configs[0]; c++) {
        tb_t *tb = tb_new();
        for (const char *const *cmd = configs[c]; *cmd; cmd++) tb_cmd(tb, *cmd);
        tb->n = 0;
        tb_send(tb, "STREAM 0\n", 9);
        while (tb->vb.fw.state != FW_STREAM_RUN) fw_step(&tb->vb.fw);
        uint64_t prev = tb->vb.fw.t_check, lo = UINT64_MAX, hi = 0;
        int seen = 0;
        for (long i = 0; i < 5000000L && seen < 6; i++) {
            fw_step(&tb->vb.fw);
            if (tb->vb.fw.t_check == prev) continue;
            uint64_t d = tb->vb.fw.t_check - prev; /* ticks: us at TICKHZ=1000000 */
            prev = tb->vb.fw.t_check;
            if (d < lo) lo = d;
            if (d > hi) hi = d;
            seen++;
        }
        CHECK_EQ(seen, 6);
        if (hi > FW_SENSOR_CHECK_US || lo < FW_SENSOR_CHECK_US * 9u / 10u)
            printf("  config %zu: checks %llu..%llu us apart\n", c, (unsigned long long)lo,
                   (unsigned long long)hi);
        CHECK(hi <= FW_SENSOR_CHECK_US);
        CHECK(lo >= FW_SENSOR_CHECK_US * 9u / 10u);
        tb_send(tb, "STOP\n", 5);
        tb_run(tb);
        free(tb);
    }
    /* a reset while the stream settles (21 s at 0.10 Hz): seen before the first frame */
    tb_t *tb = tb_new();
    tb_cmd(tb, "ODR 0.10");
    tb->n = 0;
    tb_send(tb, "STREAM 5\n", 9);
    for (int i = 0; i < 50; i++) fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.fw.state, FW_STREAM_SETTLE);
    fake_adxl_power_on(&tb->vb.sensor);
    tb_run(tb);
    CHECK(out_has(tb, "END FRAMES=0 TICKS=0 TICKHZ=1000000 STATUS=ERROR\r\n"));
    free(tb);
}

/* ---- a sensor lost and back between commands, seen through *IDN? ----------------------- */

static void test_idn_lost_and_back(void)
{
    tb_t *tb = tb_new(); /* present at power-up */
    tb_cmd(tb, "ODR 800");
    tb->vb.sensor.present = 0;
    CHECK(strstr(tb_cmd(tb, "*IDN?"), "DEVID=0x00\r\n"));
    CHECK(strstr(tb_cmd(tb, "STAT?"), " SENSOR=MISSING "));
    tb->vb.sensor.present = 1;
    fake_adxl_power_on(&tb->vb.sensor); /* back, in standby with its reset values */
    CHECK(strstr(tb_cmd(tb, "*IDN?"), "DEVID=0xE6\r\n"));
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=1 "));
    CHECK_STR(tb_cmd(tb, "REG? 0x2D"), "OK 0x08\r\n"); /* measuring again */
    CHECK_STR(tb_cmd(tb, "REG? 0x2C"), "OK 0x0D\r\n"); /* the configured 800 Hz */
    /* lost and back twice: counted each time */
    tb->vb.sensor.present = 0;
    tb_cmd(tb, "*IDN?");
    tb->vb.sensor.present = 1;
    fake_adxl_power_on(&tb->vb.sensor);
    tb_cmd(tb, "*IDN?");
    CHECK(strstr(tb_cmd(tb, "STAT?"), " REINIT=2 "));
    free(tb);
}

/* ---- the baud fallback deadline past 2^32 microseconds (71.6 min of uptime) ------------- */

static void test_baud_fallback_past_2p32_us(void)
{
    static const uint64_t S = 1000000000000ULL;
    static const uint64_t US32 = 4294967296ULL * 1000000ULL; /* 2^32 us in ps */
    tb_t *tb = tb_new();
    vboard_idle_until(&tb->vb, US32 - S); /* switch 1 s before 2^32 us, confirm due after it */
    CHECK_STR(tb_cmd(tb, "BAUD 57600"), "OK 57600 BRR=0x04E2\r\n");
    vboard_idle_until(&tb->vb, tb->vb.now_ps + S / 2);
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x04E2);
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 14 * S / 10); /* 1.9 s: still waiting */
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x04E2);
    CHECK_EQ(tb->vb.fw.baudfb, 0);
    vboard_idle_until(&tb->vb, tb->vb.now_ps + 2 * S / 10); /* 2.1 s */
    fw_step(&tb->vb.fw);
    CHECK_EQ(tb->vb.brr, 0x0271);
    CHECK_EQ(tb->vb.fw.baudfb, 1);
    /* and a switch confirmed in time stays, across the same boundary */
    tb_t *tc = tb_new();
    vboard_idle_until(&tc->vb, US32 - S / 2);
    CHECK_STR(tb_cmd(tc, "BAUD 57600"), "OK 57600 BRR=0x04E2\r\n");
    vboard_idle_until(&tc->vb, tc->vb.now_ps + S);
    CHECK_STR(tb_cmd(tc, "PING"), "OK PONG\r\n");
    vboard_idle_until(&tc->vb, tc->vb.now_ps + 3 * S);
    fw_step(&tc->vb.fw);
    CHECK_EQ(tc->vb.brr, 0x04E2);
    free(tc);
    free(tb);
}

int main(int argc, char **argv)
{
    static const test_t tests[] = {
        {"tables", test_tables},
        {"numbers", test_numbers},
        {"line", test_line},
        {"ring", test_ring},
        {"uart_model", test_uart_model},
        {"fake_and_driver", test_fake_and_driver},
        {"protocol_basics", test_protocol_basics},
        {"streams", test_streams},
        {"frame_checked", test_frame_checked},
        {"first_sample_discard", test_first_sample_discard},
        {"stop_busy_missing", test_stop_busy_missing},
        {"baud_switch", test_baud_switch},
        {"baud_switch_details", test_baud_switch_details},
        {"clock_wrap", test_clock_wrap},
        {"sensor_reinit", test_sensor_reinit},
        {"register_defaults_and_rules", test_register_defaults_and_rules},
        {"timeouts", test_timeouts},
        {"longest_reply", test_longest_reply},
        {"garbage", test_garbage},
        {"rx_overrun", test_rx_overrun},
        {"sensor_check_registers", test_sensor_check_registers},
        {"sensor_check_window", test_sensor_check_window},
        {"idn_lost_and_back", test_idn_lost_and_back},
        {"baud_fallback_past_2p32_us", test_baud_fallback_past_2p32_us},
    };
    /* test_core [NAME...]: only the tests whose name contains one of the arguments */
    for (size_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
        int run = argc < 2;
        for (int a = 1; a < argc && !run; a++) run = strstr(tests[i].name, argv[a]) != 0;
        if (run) tests[i].fn();
    }
    return h_summary();
}
