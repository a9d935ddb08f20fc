/* Command protocol v1 (see fw.h and docs/protocol.md). */
#include "fw.h"
#include "fw_num.h"
#include "fw_tables.h"

#define DEFAULT_RATE_CODE 0x0A /* 100 Hz */
#define DEFAULT_SPI_MICRO (2250000ULL * FW_MICRO)
#define BAUD_CONFIRM_S 2u
#define MAX_TOKENS 4

typedef struct {
    const char *s;
    size_t n;
} tok_t;

/* ---- output ------------------------------------------------------------------------------ */

/* A TX wait that times out would let the next write overwrite a byte still pending, so the
 * byte is dropped, counted (TXTO) and the rest of the reply line is dropped too (tx_dead,
 * cleared before the next reply) instead of waiting out every byte. */
static void out_c(fw_t *fw, char c)
{
    if (fw->tx_dead) return;
    if (!fw->port->tx_wait(fw->port->ctx, FW_PACING_B2B)) {
        fw->txto++;
        fw->tx_dead = 1;
        return;
    }
    fw->port->put(fw->port->ctx, (uint8_t)c);
}

static void out_s(fw_t *fw, const char *s)
{
    while (*s) out_c(fw, *s++);
}

static void out_u64(fw_t *fw, uint64_t v)
{
    char tmp[21];
    int i = 0;
    do {
        tmp[i++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v && i < 20);
    while (i) out_c(fw, tmp[--i]);
}

static void out_hex(fw_t *fw, uint32_t v, int digits)
{
    static const char hex[] = "0123456789ABCDEF";
    out_s(fw, "0x");
    for (int i = digits - 1; i >= 0; i--) out_c(fw, hex[(v >> (4 * i)) & 0xF]);
}

static void out_eol(fw_t *fw) { out_s(fw, "\r\n"); }

static void reply_ok(fw_t *fw) { out_s(fw, "OK\r\n"); }

/** Send "ERR <code> <text>" and count it (commands answered with ERR). Returns 0. */
static int reply_err(fw_t *fw, unsigned code, const char *text)
{
    out_s(fw, "ERR ");
    out_u64(fw, code);
    out_c(fw, ' ');
    out_s(fw, text);
    out_eol(fw);
    fw->cmderr++;
    return 0;
}

/* ---- configuration ----------------------------------------------------------------------- */

static uint64_t now(fw_t *fw) { return fw->port->ticks(fw->port->ctx); }

static void apply_sensor(fw_t *fw)
{
    uint8_t fmt = fw_data_format(fw->range_code, fw->full_res);
    adxl_apply(&fw->adxl, fw->rate_code, fmt);
    fw->exp_bw_rate = fw->rate_code;
    fw->exp_data_format = fmt;
    fw->exp_power_ctl = ADXL_POWER_CTL_MEASURE;
    fw->measure_tick = now(fw);
}

/** Datasheet defaults of every writable register, then the configuration (power-up, *RST,
 *  and a re-initialisation). */
static void sensor_init(fw_t *fw)
{
    adxl_write_defaults(&fw->adxl);
    apply_sensor(fw);
}

/** Probe DEVID. A sensor that was missing (or not answering) and now answers has powered up
 *  with its reset values: it is initialised again (counted in REINIT). 1 when present. */
static int sensor_probe(fw_t *fw)
{
    int ok = adxl_probe(&fw->adxl);
    if (ok && !fw->sensor_ok) {
        fw->sensor_ok = 1;
        sensor_init(fw);
        fw->reinit++;
    }
    fw->sensor_ok = (uint8_t)ok;
    return ok;
}

/** Read back BW_RATE, POWER_CTL and DATA_FORMAT: 1 when they hold what the firmware last
 *  wrote (configuration or REG), 0 after a sensor reset (brown-out) or a bus fault. */
static int sensor_config_ok(fw_t *fw)
{
    adxl_t *a = &fw->adxl;
    uint8_t bw = adxl_read_reg(a, ADXL_REG_BW_RATE);
    uint8_t pc = adxl_read_reg(a, ADXL_REG_POWER_CTL);
    uint8_t df = adxl_read_reg(a, ADXL_REG_DATA_FORMAT);
    if (a->fault) return 0;
    return ((bw ^ fw->exp_bw_rate) & FW_BW_RATE_MASK) == 0 &&
           ((pc ^ fw->exp_power_ctl) & FW_POWER_CTL_MASK) == 0 &&
           ((df ^ fw->exp_data_format) & FW_DATA_FORMAT_MASK) == 0;
}

static void set_defaults(fw_t *fw)
{
    fw->rate_code = DEFAULT_RATE_CODE;
    fw->range_code = 0;
    fw->full_res = 1;
    fw->axis = 0;
    fw->readmode = FW_READ_PAIR;
    fw->pacing = FW_PACING_TC;
    fw->frame_fmt = FW_FRAME_PAPER;
    fw->spi_div = fw_spi_divider(DEFAULT_SPI_MICRO, fw->port->spi_clk_hz);
    if (fw->spi_div == 0) fw->spi_div = 2;
    if (!fw->port->set_spi_div(fw->port->ctx, fw->spi_div)) fw->adxl.bus_errors++;
}

/** Drop input received before a baud change: the board's ring and the line assembler. */
static void discard_input(fw_t *fw)
{
    if (fw->port->rx_flush) fw->port->rx_flush(fw->port->ctx);
    fw_line_reset(&fw->line);
}

static uint32_t default_brr(const fw_t *fw)
{
    uint32_t brr = fw_usart_brr(FW_BAUD_DEFAULT * FW_MICRO, fw->port->usart_clk_hz);
    if (brr == 0) brr = (fw->port->usart_clk_hz + FW_BAUD_DEFAULT / 2) / FW_BAUD_DEFAULT;
    return brr;
}

void fw_init(fw_t *fw, const fw_port_t *port, adxl_bus_t bus)
{
    fw->port = port;
    adxl_init(&fw->adxl, bus);
    fw_line_reset(&fw->line);
    fw->state = FW_IDLE;
    fw->stop_req = 0;
    fw->stream_error = 0;
    fw->tx_dead = 0;
    fw->frame_len = FW_FRAME_BYTES;
    fw->stream_n = fw->stream_sent = fw->ignored = 0;
    fw->frames_total = fw->cmderr = fw->baudfb = 0;
    fw->txto = fw->reinit = 0;
    fw->rxerr = fw->rxovf = 0;
    fw->baud_pending = 0;
    fw->baud_switch_tick = 0;
    fw->brr = default_brr(fw);
    if (!port->set_brr(port->ctx, fw->brr)) fw->txto++;
    set_defaults(fw);
    fw->sensor_ok = (uint8_t)adxl_probe(&fw->adxl);
    sensor_init(fw); /* also when missing: harmless, and a sensor slow to answer is covered */
}

int fw_streaming(const fw_t *fw) { return fw->state != FW_IDLE; }

/* ---- argument helpers -------------------------------------------------------------------- */

/** Parse an argument; on failure sends ERR 101 (syntax) or ERR 102 (range) and returns 0. */
static int arg_number(fw_t *fw, const tok_t *t, fw_num_t *v, const char *range_text)
{
    fw_num_status_t st = fw_parse_number(t->s, t->n, v);
    if (st == FW_NUM_SYNTAX) return reply_err(fw, 101, "expected a number");
    if (st == FW_NUM_RANGE) return reply_err(fw, 102, range_text);
    return 1;
}

static int arg_integer(fw_t *fw, const tok_t *t, fw_num_t *v, const char *range_text)
{
    if (!arg_number(fw, t, v, range_text)) return 0;
    if (!v->is_integer) return reply_err(fw, 101, "expected an integer");
    return 1;
}

/* ---- replies ----------------------------------------------------------------------------- */

static const char *axis_name(unsigned a) { return a == 0 ? "X" : a == 1 ? "Y" : "Z"; }
static const char *readmode_name(unsigned m) { return m == FW_READ_BURST ? "BURST" : "PAIR"; }
static const char *pacing_name(unsigned p) { return p == FW_PACING_B2B ? "B2B" : "TC"; }
static const char *frame_name(unsigned f) { return f == FW_FRAME_CHECKED ? "CHECKED" : "PAPER"; }

static void out_baud(fw_t *fw)
{
    out_u64(fw, fw_achieved_baud(fw->brr, fw->port->usart_clk_hz));
    out_s(fw, " BRR=");
    out_hex(fw, fw->brr, 4);
}

static void out_odr_list(fw_t *fw)
{
    out_s(fw, "ERR 102 ODR not allowed (");
    for (unsigned c = 0; c < 16; c++) {
        if (c) out_c(fw, ' ');
        out_s(fw, fw_odr_text(c));
    }
    out_s(fw, ")\r\n");
    fw->cmderr++;
}

static void reply_conf(fw_t *fw)
{
    out_s(fw, "OK ODR=");
    out_s(fw, fw_odr_text(fw->rate_code));
    out_s(fw, " RANGE=");
    out_u64(fw, 2u << fw->range_code);
    out_s(fw, " FULLRES=");
    out_u64(fw, fw->full_res);
    out_s(fw, " AXIS=");
    out_s(fw, axis_name(fw->axis));
    out_s(fw, " SPI=");
    out_u64(fw, fw->port->spi_clk_hz / fw->spi_div);
    out_s(fw, " BAUD=");
    out_u64(fw, fw_achieved_baud(fw->brr, fw->port->usart_clk_hz));
    out_s(fw, " READMODE=");
    out_s(fw, readmode_name(fw->readmode));
    out_s(fw, " PACING=");
    out_s(fw, pacing_name(fw->pacing));
    out_s(fw, " FRAME=");
    out_s(fw, frame_name(fw->frame_fmt));
    out_eol(fw);
}

static void reply_stat(fw_t *fw)
{
    out_s(fw, "OK FRAMES=");
    out_u64(fw, fw->frames_total);
    out_s(fw, " TICKS=");
    out_u64(fw, now(fw));
    out_s(fw, " TICKHZ=");
    out_u64(fw, fw->port->tick_hz);
    out_s(fw, " RXERR=");
    out_u64(fw, fw->rxerr);
    out_s(fw, " RXOVF=");
    out_u64(fw, fw->rxovf);
    out_s(fw, " CMDERR=");
    out_u64(fw, fw->cmderr);
    out_s(fw, " BAUDFB=");
    out_u64(fw, fw->baudfb);
    out_s(fw, adxl_devid_ok(fw->adxl.devid) ? " SENSOR=OK DEVID=" : " SENSOR=MISSING DEVID=");
    out_hex(fw, fw->adxl.devid, 2);
    out_s(fw, " CLK=");
    out_s(fw, fw->port->clock ? fw->port->clock : "HSE");
    out_s(fw, " SPITO=");
    out_u64(fw, fw->adxl.bus_errors);
    out_s(fw, " TXTO=");
    out_u64(fw, fw->txto);
    out_s(fw, " REINIT=");
    out_u64(fw, fw->reinit);
    out_s(fw, " RESET=");
    out_s(fw, fw->port->reset_cause ? fw->port->reset_cause : "NONE");
    out_eol(fw);
}

static void reply_idn(fw_t *fw)
{
    out_s(fw, "OK benchctl-fw," FW_VERSION "," FW_BUILD ",");
    out_s(fw, fw->port->board);
    out_s(fw, ",DEVID=");
    out_hex(fw, fw->adxl.devid, 2);
    out_eol(fw);
}

/** ERR 105 for a command whose SPI transaction timed out (the sensor or bus is stuck). */
static int bus_error(fw_t *fw)
{
    return reply_err(fw, 105, "sensor not answering (SPI timeout)");
}

static int sensor_missing(fw_t *fw)
{
    out_s(fw, "ERR 105 sensor missing (DEVID=");
    out_hex(fw, fw->adxl.devid, 2);
    out_s(fw, ")\r\n");
    fw->cmderr++;
    return 0;
}

/* ---- commands ---------------------------------------------------------------------------- */

static int want_args(fw_t *fw, int ntok, int nargs)
{
    if (ntok - 1 < nargs) return reply_err(fw, 101, "missing argument");
    if (ntok - 1 > nargs) return reply_err(fw, 101, "extra argument");
    return 1;
}

static int is_kw(const tok_t *t, const char *kw) { return fw_token_is(t->s, t->n, kw); }

static int cmd_set_odr(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_number(fw, a, &v, "ODR not allowed")) return 0;
    int code = fw_rate_code(v.micro);
    if (code < 0) {
        out_odr_list(fw);
        return 0;
    }
    fw->rate_code = (uint8_t)code;
    apply_sensor(fw);
    if (fw->adxl.fault) return bus_error(fw); /* kept: applied again at the next init */
    out_s(fw, "OK ");
    out_s(fw, fw_odr_text(fw->rate_code));
    out_eol(fw);
    return 1;
}

static int cmd_set_range(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_number(fw, a, &v, "range not allowed (2 4 8 16)")) return 0;
    int rc = v.micro % FW_MICRO ? -1 : fw_range_code(v.whole);
    if (rc < 0) return reply_err(fw, 102, "range not allowed (2 4 8 16)");
    fw->range_code = (uint8_t)rc;
    apply_sensor(fw);
    if (fw->adxl.fault) return bus_error(fw);
    out_s(fw, "OK ");
    out_u64(fw, 2u << fw->range_code);
    out_eol(fw);
    return 1;
}

static int cmd_set_fullres(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_number(fw, a, &v, "FULLRES not allowed (0 1)")) return 0;
    if (v.micro != 0 && v.micro != FW_MICRO) return reply_err(fw, 102, "FULLRES not allowed (0 1)");
    fw->full_res = v.micro ? 1 : 0;
    apply_sensor(fw);
    if (fw->adxl.fault) return bus_error(fw);
    out_s(fw, fw->full_res ? "OK 1\r\n" : "OK 0\r\n");
    return 1;
}

static int cmd_set_axis(fw_t *fw, const tok_t *a)
{
    static const char *const names[3] = {"X", "Y", "Z"};
    for (unsigned i = 0; i < 3; i++) {
        if (is_kw(a, names[i])) {
            fw->axis = (uint8_t)i;
            out_s(fw, "OK ");
            out_s(fw, names[i]);
            out_eol(fw);
            return 1;
        }
    }
    return reply_err(fw, 102, "axis not allowed (X Y Z)");
}

static int cmd_set_spi(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_number(fw, a, &v, "SPI clock not allowed")) return 0;
    uint32_t div = fw_spi_divider(v.micro, fw->port->spi_clk_hz);
    if (div == 0) return reply_err(fw, 102, "SPI clock not allowed (>= clock/256, <= 5 MHz)");
    fw->spi_div = div;
    if (!fw->port->set_spi_div(fw->port->ctx, div)) {
        fw->adxl.bus_errors++;
        return bus_error(fw);
    }
    out_s(fw, "OK ");
    out_u64(fw, fw->port->spi_clk_hz / div);
    out_eol(fw);
    return 1;
}

static int cmd_set_baud(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_number(fw, a, &v, "baud not allowed (1200..4500000, error <= 2 %)")) return 0;
    uint32_t brr = fw_usart_brr(v.micro, fw->port->usart_clk_hz);
    if (brr == 0) return reply_err(fw, 102, "baud not allowed (1200..4500000, error <= 2 %)");
    fw->brr = brr;
    out_s(fw, "OK ");
    out_baud(fw); /* at the old rate */
    out_eol(fw);
    /* the reply has left the shift register before BRR changes (else its tail is garbled) */
    if (!fw->port->tx_wait(fw->port->ctx, FW_PACING_TC)) fw->txto++;
    if (!fw->port->set_brr(fw->port->ctx, brr)) fw->txto++;
    discard_input(fw); /* bytes received at the old rate after BAUD: dropped */
    fw->baud_pending = 1;
    fw->baud_switch_tick = now(fw);
    return 2; /* success that does not confirm a switch */
}

static int cmd_choice(fw_t *fw, const tok_t *a, const char *k0, const char *k1, uint8_t *field,
                      const char *err_text)
{
    if (is_kw(a, k0)) *field = 0;
    else if (is_kw(a, k1)) *field = 1;
    else return reply_err(fw, 102, err_text);
    out_s(fw, "OK ");
    out_s(fw, *field ? k1 : k0);
    out_eol(fw);
    return 1;
}

static int cmd_reg_read(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_integer(fw, a, &v, "register not allowed (0x00..0x3F)")) return 0;
    if (v.whole > 0x3F) return reply_err(fw, 102, "register not allowed (0x00..0x3F)");
    uint8_t value = adxl_read_reg(&fw->adxl, (uint8_t)v.whole);
    if (fw->adxl.fault) return bus_error(fw);
    out_s(fw, "OK ");
    out_hex(fw, value, 2);
    out_eol(fw);
    return 1;
}

static int cmd_reg_write(fw_t *fw, const tok_t *a, const tok_t *b)
{
    fw_num_t r, v;
    if (!arg_integer(fw, a, &r, "register not allowed (0x00..0x3F)")) return 0;
    if (!arg_integer(fw, b, &v, "value not allowed (0x00..0xFF)")) return 0;
    if (r.whole > 0x3F) return reply_err(fw, 102, "register not allowed (0x00..0x3F)");
    if (!adxl_reg_writable((uint8_t)r.whole))
        return reply_err(fw, 102, "register not writable (reserved or read-only)");
    if (v.whole > 0xFF) return reply_err(fw, 102, "value not allowed (0x00..0xFF)");
    uint8_t reg = (uint8_t)r.whole, value = (uint8_t)v.whole;
    uint8_t old = reg == ADXL_REG_POWER_CTL ? adxl_read_reg(&fw->adxl, ADXL_REG_POWER_CTL) : 0;
    adxl_write_reg(&fw->adxl, reg, value);
    if (fw->adxl.fault) return bus_error(fw);
    /* the read-back expects what was written last, by the configuration or by hand */
    if (reg == ADXL_REG_BW_RATE) fw->exp_bw_rate = value;
    if (reg == ADXL_REG_POWER_CTL) fw->exp_power_ctl = value;
    if (reg == ADXL_REG_DATA_FORMAT) fw->exp_data_format = value;
    uint8_t was_pending = fw->adxl.discard_pending;
    adxl_note_write(&fw->adxl, reg, old, value);
    if (fw->adxl.discard_pending && !was_pending) fw->measure_tick = now(fw);
    reply_ok(fw);
    return 1;
}

static int cmd_stream(fw_t *fw, const tok_t *a)
{
    fw_num_t v;
    if (!arg_integer(fw, a, &v, "frame count not allowed (0..4294967295)")) return 0;
    if (v.whole > 0xFFFFFFFFULL) return reply_err(fw, 102, "frame count not allowed (0..4294967295)");
    if (!sensor_probe(fw)) return fw->adxl.fault ? bus_error(fw) : sensor_missing(fw);
    if (!sensor_config_ok(fw)) {
        /* registers lost since they were written (a sensor reset that DEVID cannot show):
         * initialise again, so the stream never sends a standby sensor's frozen data */
        sensor_init(fw);
        fw->reinit++;
        if (!sensor_config_ok(fw))
            return fw->adxl.fault ? bus_error(fw)
                                  : reply_err(fw, 105, "sensor does not keep its configuration");
    }
    out_s(fw, "OK STREAM ");
    out_u64(fw, v.whole);
    out_eol(fw);
    fw->stream_n = (uint32_t)v.whole;
    fw->stream_sent = 0;
    fw->ignored = 0;
    fw->stop_req = 0;
    fw->stream_error = 0;
    fw->t0 = fw->t_next = 0;
    fw->t_check = now(fw); /* the sensor was just checked */
    fw->state = FW_STREAM_SETTLE;
    /* The first sample after Measure is discarded: the stream starts with the second one.
     * Sample k arrives 1.1 ms + (k+1) periods P after Measure; the sensor clock is assumed
     * nominal or up to 10 % slow (P..10P/9). So at 1.1 ms + 1.5 P sample 0 is there and
     * sample 1 is not; after 1.1 ms + 20P/9 sample 1 is surely there. */
    uint64_t period = fw_odr_period_ticks(fw->rate_code, fw->port->tick_hz);
    uint64_t wake = fw->measure_tick + fw->port->tick_hz / 909u; /* 1.1 ms */
    uint64_t t = now(fw);
    if (!fw->adxl.discard_pending || t >= wake + period * 20u / 9u) {
        fw->adxl.discard_pending = 0;
        fw->settle_phase = 3; /* start at once */
        fw->settle_deadline = t;
    } else if (t >= wake + 2u * period) {
        fw->settle_phase = 2; /* sample 0 or 1 in the registers: wait until 1 surely is */
        fw->settle_deadline = wake + period * 20u / 9u;
    } else {
        fw->settle_phase = 0; /* discard sample 0 at 1.1 ms + 1.5 P, then wait for DATA_READY */
        fw->settle_deadline = wake + period * 3u / 2u;
    }
    return 1;
}

/** Tokenize buf in place (SP/TAB separators); returns the count (MAX_TOKENS+1 = too many). */
static int tokenize(const char *buf, size_t len, tok_t *t)
{
    int n = 0;
    size_t i = 0;
    while (i < len) {
        while (i < len && (buf[i] == ' ' || buf[i] == '\t')) i++;
        if (i >= len) break;
        size_t start = i;
        while (i < len && buf[i] != ' ' && buf[i] != '\t') i++;
        if (n == MAX_TOKENS) return MAX_TOKENS + 1;
        t[n].s = buf + start;
        t[n].n = i - start;
        n++;
    }
    return n;
}

/** Execute one command line; returns 1 when it was answered OK (confirms a baud switch). */
static int execute(fw_t *fw, const tok_t *t, int n)
{
    const tok_t *k = &t[0];
    const tok_t *a = n > 1 ? &t[1] : 0;
    if (is_kw(k, "*IDN?")) {
        if (!want_args(fw, n, 0)) return 0;
        sensor_probe(fw);
        reply_idn(fw);
        return 1;
    }
    if (is_kw(k, "*RST")) {
        if (!want_args(fw, n, 0)) return 0;
        set_defaults(fw);
        fw->sensor_ok = (uint8_t)adxl_probe(&fw->adxl);
        sensor_init(fw);
        if (fw->adxl.fault) return bus_error(fw);
        reply_ok(fw);
        return 1;
    }
    if (is_kw(k, "PING")) {
        if (!want_args(fw, n, 0)) return 0;
        out_s(fw, "OK PONG\r\n");
        return 1;
    }
    if (is_kw(k, "STOP")) {
        if (!want_args(fw, n, 0)) return 0;
        reply_ok(fw);
        return 1;
    }
    if (is_kw(k, "CONF?")) {
        if (!want_args(fw, n, 0)) return 0;
        reply_conf(fw);
        return 1;
    }
    if (is_kw(k, "STAT?")) {
        if (!want_args(fw, n, 0)) return 0;
        reply_stat(fw);
        return 1;
    }
    if (is_kw(k, "FRAME?")) {
        if (!want_args(fw, n, 0)) return 0;
        out_s(fw, "OK ");
        out_s(fw, frame_name(fw->frame_fmt));
        out_eol(fw);
        return 1;
    }
    if (is_kw(k, "ODR?") || is_kw(k, "RANGE?") || is_kw(k, "FULLRES?") || is_kw(k, "AXIS?") ||
        is_kw(k, "SPI?") || is_kw(k, "BAUD?") || is_kw(k, "READMODE?") || is_kw(k, "PACING?")) {
        if (!want_args(fw, n, 0)) return 0;
        out_s(fw, "OK ");
        switch (k->s[0] | 0x20) {
        case 'o': out_s(fw, fw_odr_text(fw->rate_code)); break;
        case 'r':
            if ((k->s[1] | 0x20) == 'a') out_u64(fw, 2u << fw->range_code);
            else out_s(fw, readmode_name(fw->readmode));
            break;
        case 'f': out_u64(fw, fw->full_res); break;
        case 'a': out_s(fw, axis_name(fw->axis)); break;
        case 's': out_u64(fw, fw->port->spi_clk_hz / fw->spi_div); break;
        case 'b': out_baud(fw); break;
        default: out_s(fw, pacing_name(fw->pacing)); break;
        }
        out_eol(fw);
        return 1;
    }
    if (is_kw(k, "REG?")) return want_args(fw, n, 1) ? cmd_reg_read(fw, a) : 0;
    if (is_kw(k, "REG")) return want_args(fw, n, 2) ? cmd_reg_write(fw, a, &t[2]) : 0;
    if (is_kw(k, "ODR")) return want_args(fw, n, 1) ? cmd_set_odr(fw, a) : 0;
    if (is_kw(k, "RANGE")) return want_args(fw, n, 1) ? cmd_set_range(fw, a) : 0;
    if (is_kw(k, "FULLRES")) return want_args(fw, n, 1) ? cmd_set_fullres(fw, a) : 0;
    if (is_kw(k, "AXIS")) return want_args(fw, n, 1) ? cmd_set_axis(fw, a) : 0;
    if (is_kw(k, "SPI")) return want_args(fw, n, 1) ? cmd_set_spi(fw, a) : 0;
    if (is_kw(k, "BAUD")) return want_args(fw, n, 1) ? cmd_set_baud(fw, a) : 0;
    if (is_kw(k, "READMODE"))
        return want_args(fw, n, 1) ? cmd_choice(fw, a, "PAIR", "BURST", &fw->readmode,
                                                "read mode not allowed (PAIR BURST)")
                                   : 0;
    if (is_kw(k, "PACING"))
        return want_args(fw, n, 1)
                   ? cmd_choice(fw, a, "TC", "B2B", &fw->pacing, "pacing not allowed (TC B2B)")
                   : 0;
    if (is_kw(k, "FRAME"))
        return want_args(fw, n, 1) ? cmd_choice(fw, a, "PAPER", "CHECKED", &fw->frame_fmt,
                                                "frame format not allowed (PAPER CHECKED)")
                                   : 0;
    if (is_kw(k, "STREAM")) return want_args(fw, n, 1) ? cmd_stream(fw, a) : 0;
    return reply_err(fw, 100, "unknown command");
}

/* ---- input ------------------------------------------------------------------------------- */

static void line_idle(fw_t *fw, fw_line_event_t ev)
{
    fw->tx_dead = 0; /* each reply line tries the transmitter afresh */
    if (ev == FW_LINE_LOST) {
        reply_err(fw, 106, "line lost bytes (receive overrun)");
        return;
    }
    if (ev == FW_LINE_TOO_LONG) {
        reply_err(fw, 103, "line too long (max 64)");
        return;
    }
    if (ev == FW_LINE_BAD_CHAR) {
        reply_err(fw, 101, "bad character");
        return;
    }
    tok_t t[MAX_TOKENS];
    int n = tokenize(fw->line.buf, fw->line.len, t);
    if (n == 0) return; /* empty line: no reply */
    fw->adxl.fault = 0;
    if (n > MAX_TOKENS) {
        reply_err(fw, 101, "too many arguments");
        return;
    }
    int ok = execute(fw, t, n);
    if (ok == 1) fw->baud_pending = 0; /* a command executed at the new rate */
}

static void line_streaming(fw_t *fw, fw_line_event_t ev)
{
    if (ev == FW_LINE_READY) {
        tok_t t[MAX_TOKENS];
        int n = tokenize(fw->line.buf, fw->line.len, t);
        if (n == 0) return;
        if (n == 1 && is_kw(&t[0], "STOP")) {
            fw->stop_req = 1;
            return;
        }
    }
    fw->ignored++;
}

void fw_rx_lost(fw_t *fw) { fw_line_mark_lost(&fw->line); }

void fw_rx_byte(fw_t *fw, uint8_t b)
{
    fw_line_event_t ev = fw_line_feed(&fw->line, b);
    if (ev == FW_LINE_NONE) return;
    if (fw->state == FW_IDLE) line_idle(fw, ev);
    else line_streaming(fw, ev);
}

/* ---- stream scheduler -------------------------------------------------------------------- */

static void stream_finish(fw_t *fw)
{
    const char *status = "DONE";
    if (fw->stream_error) status = "ERROR";
    else if (!(fw->stream_n && fw->stream_sent >= fw->stream_n) && fw->stop_req) status = "STOPPED";
    fw->state = FW_IDLE;
    fw->tx_dead = 0;
    out_s(fw, "END FRAMES=");
    out_u64(fw, fw->stream_sent);
    out_s(fw, " TICKS=");
    out_u64(fw, fw->stream_sent ? fw->t_next - fw->t0 : 0);
    out_s(fw, " TICKHZ=");
    out_u64(fw, fw->port->tick_hz);
    out_s(fw, " STATUS=");
    out_s(fw, status);
    out_eol(fw);
    if (fw->ignored) {
        out_s(fw, "ERR 104 busy: ");
        out_u64(fw, fw->ignored);
        out_s(fw, " command(s) ignored during stream\r\n");
        fw->cmderr++; /* one ERR line (as the simulator counts it) */
    }
}

/** Read the next sample and encode its frame (frame k = stream_sent carries SEQ k mod 256);
 *  a failed SPI transaction ends the stream (STATUS=ERROR). Runs in the slot that overlaps the
 *  last byte on the wire, so the CRC (3 table look-ups) adds no time between frames. */
static void read_sample(fw_t *fw)
{
    fw->adxl.fault = 0;
    adxl_read_sample(&fw->adxl, fw_axis_reg(fw->axis), (fw_readmode_t)fw->readmode, fw->sample);
    if (fw->adxl.fault) fw->stream_error = 1;
    if (fw->frame_fmt == FW_FRAME_CHECKED) {
        fw_frame_encode_checked(fw->frame, (uint8_t)fw->stream_sent, fw->sample);
        fw->frame_len = FW_FRAME_CHECKED_BYTES;
    } else {
        fw_frame_encode(fw->frame, fw->sample);
        fw->frame_len = FW_FRAME_BYTES;
    }
}

/** A TX wait of the stream; a timeout ends the stream (STATUS=ERROR). */
static int stream_tx_wait(fw_t *fw)
{
    if (fw->port->tx_wait(fw->port->ctx, (fw_pacing_t)fw->pacing)) return 1;
    fw->txto++;
    fw->stream_error = 1;
    return 0;
}

/** The mid-stream check: DEVID and the three configuration registers. 0 on any difference. */
static int stream_sensor_check(fw_t *fw)
{
    fw->adxl.fault = 0;
    if (!adxl_probe(&fw->adxl)) {
        fw->sensor_ok = 0; /* the next probe that sees it again initialises it */
        return 0;
    }
    return sensor_config_ok(fw);
}

static void stream_start(fw_t *fw)
{
    /* the settling may have lasted long (21 s at 0.10 Hz): the sensor is checked again before
     * the first sample, so the first frame is as fresh from a check as every later one */
    if (!stream_sensor_check(fw)) {
        fw->stream_error = 1;
        fw->t0 = fw->t_next = now(fw);
        fw->state = FW_STREAM_RUN;
        return;
    }
    fw->t_check = now(fw);
    read_sample(fw);
    stream_tx_wait(fw);
    fw->t0 = fw->t_next = fw->t_slot = now(fw);
    fw->state = FW_STREAM_RUN;
}

/** Whether this frame slot runs the mid-stream check: when waiting one more slot (as long as
 *  the last one) would leave more than FW_SENSOR_CHECK_US since the previous check. */
static int check_due(fw_t *fw)
{
    uint64_t t = now(fw);
    uint64_t slot = t - fw->t_slot;
    fw->t_slot = t;
    uint64_t limit = (uint64_t)FW_SENSOR_CHECK_US * fw->port->tick_hz / 1000000u;
    if (t - fw->t_check + slot < limit) return 0;
    fw->t_check = t;
    return 1;
}

static void stream_settle(fw_t *fw)
{
    if (fw->stop_req || fw->stream_error) {
        stream_finish(fw);
        return;
    }
    /* each settle step polls INT_SOURCE over SPI (this is also what makes time pass on the
     * SIL's virtual clock while the firmware waits) */
    fw->adxl.fault = 0;
    uint8_t src = fw->settle_phase == 3 ? 0 : adxl_read_reg(&fw->adxl, ADXL_REG_INT_SOURCE);
    if (fw->adxl.fault) {
        fw->stream_error = 1;
        return;
    }
    uint64_t t = now(fw);
    switch (fw->settle_phase) {
    case 0: /* until sample 0 is surely in the registers, then read and drop it */
        if (t < fw->settle_deadline) return;
        read_sample(fw); /* also clears DATA_READY */
        fw->settle_phase = 1;
        fw->settle_deadline = t + fw_odr_period_ticks(fw->rate_code, fw->port->tick_hz) + 1u;
        return;
    case 1: /* until DATA_READY: sample 1 (bounded: a sensor that never updates) */
        if (t < fw->settle_deadline && !(src & ADXL_INT_DATA_READY)) return;
        break;
    case 2:
        if (t < fw->settle_deadline) return;
        break;
    default: break;
    }
    fw->adxl.discard_pending = 0;
    stream_start(fw);
}

static void stream_frame(fw_t *fw)
{
    const fw_port_t *p = fw->port;
    if (fw->stream_error || (fw->stream_n && fw->stream_sent >= fw->stream_n) || fw->stop_req) {
        stream_finish(fw);
        return;
    }
    /* a timed-out wait ends the stream before the next write could overwrite a pending byte;
     * FRAMES counts the frames whose bytes (3, or 5 checked) were all written */
    unsigned last = fw->frame_len - 1u;
    for (unsigned i = 0; i < last; i++) {
        p->put(p->ctx, fw->frame[i]);
        if (!stream_tx_wait(fw)) return;
    }
    p->put(p->ctx, fw->frame[last]);
    fw->stream_sent++;
    fw->frames_total++;
    if (!fw->stream_n || fw->stream_sent < fw->stream_n) {
        /* the next sample's SPI read overlaps the last byte(s) on the wire */
        if (check_due(fw) && !stream_sensor_check(fw)) fw->stream_error = 1;
        if (!fw->stream_error) read_sample(fw);
    }
    if (!stream_tx_wait(fw)) return;
    fw->t_next = now(fw);
}

void fw_step(fw_t *fw)
{
    switch (fw->state) {
    case FW_STREAM_SETTLE: stream_settle(fw); break;
    case FW_STREAM_RUN: stream_frame(fw); break;
    default:
        if (fw->baud_pending &&
            now(fw) - fw->baud_switch_tick >= (uint64_t)BAUD_CONFIRM_S * fw->port->tick_hz) {
            fw->baud_pending = 0;
            fw->brr = default_brr(fw);
            if (!fw->port->set_brr(fw->port->ctx, fw->brr)) fw->txto++;
            discard_input(fw); /* a partial line received at the wrong rate is dropped */
            fw->baudfb++;
        }
        break;
    }
}
