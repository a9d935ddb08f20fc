/* The command protocol v1 (docs/protocol.md): command handlers, stream scheduler, counters.
 * Portable: everything hardware-specific goes through fw_port_t and the ADXL346 bus. */
#ifndef FW_H
#define FW_H

#include "adxl346.h"
#include "fw_line.h"
#include "fw_types.h"

#ifndef FW_VERSION
#define FW_VERSION "1.0.0"
#endif
#ifndef FW_BUILD
#define FW_BUILD "unknown"
#endif

/** During a stream the firmware re-reads DEVID and reads back BW_RATE, POWER_CTL and
 *  DATA_FORMAT (the mid-stream check; a difference ends the stream with STATUS=ERROR) in the
 *  frame slot after which one more slot would leave more than this many microseconds since the
 *  previous check (or since STREAM's own check): a sensor reset mid-stream is seen within
 *  this time (plus the check's own SPI time), whatever the frame rate. */
#define FW_SENSOR_CHECK_US 40000u

/** Bits of BW_RATE / POWER_CTL / DATA_FORMAT the read-back compares (the rest are reserved). */
#define FW_BW_RATE_MASK 0x1Fu
#define FW_POWER_CTL_MASK 0x3Fu
#define FW_DATA_FORMAT_MASK 0xEFu

/** What the core needs from a board (STM32F103, QEMU or the host SIL). Every wait is
 *  bounded in time by the board and reports whether it succeeded. */
typedef struct {
    void *ctx;
    /** Write one byte to the transmit data register (the caller has waited with tx_wait). */
    void (*put)(void *ctx, uint8_t b);
    /** Wait until the next byte may be written: TC = transmission complete, B2B = TXE.
     *  Returns 1 when ready, 0 when the wait timed out (the byte must not be written). */
    int (*tx_wait)(void *ctx, fw_pacing_t p);
    /** Program a new USART BRR (the caller has waited for TC). 0: the board's own TC check
     *  timed out (BRR written anyway). */
    int (*set_brr)(void *ctx, uint32_t brr);
    /** Program the SPI prescaler (2..256). 0: the bus did not go idle in time. */
    int (*set_spi_div)(void *ctx, uint32_t div);
    /** Discard bytes received but not yet fed to fw_rx_byte (the board's ring); may be 0. */
    void (*rx_flush)(void *ctx);
    /** Free-running MCU time base in ticks of tick_hz (64 bits: never wraps in practice). */
    uint64_t (*ticks)(void *ctx);
    uint32_t tick_hz;      /**< ticks per second (reported as TICKHZ) */
    uint32_t usart_clk_hz; /**< USART1 kernel clock (72 MHz on the bench) */
    uint32_t spi_clk_hz;   /**< SPI1 kernel clock (72 MHz on the bench) */
    const char *board;     /**< board name in *IDN? */
    const char *clock;     /**< "HSE" or "HSI" (STAT? CLK) */
    const char *reset_cause; /**< why the MCU last reset (STAT? RESET): POR PIN SW IWDG WWDG LPWR NONE */
} fw_port_t;

typedef enum { FW_IDLE = 0, FW_STREAM_SETTLE = 1, FW_STREAM_RUN = 2 } fw_state_t;

typedef struct {
    const fw_port_t *port;
    adxl_t adxl;
    fw_line_t line;
    /* configuration */
    uint8_t rate_code;
    uint8_t range_code;
    uint8_t full_res;
    uint8_t axis;
    uint8_t readmode;
    uint8_t pacing;
    uint8_t frame_fmt;      /**< fw_frame_fmt_t: PAPER (3 bytes) or CHECKED (5 bytes) */
    uint32_t spi_div;
    uint32_t brr;
    /* baud switch */
    uint8_t baud_pending;
    uint64_t baud_switch_tick;
    /* stream */
    uint8_t state;
    uint8_t stop_req;
    uint8_t stream_error;
    uint32_t stream_n;
    uint32_t stream_sent;
    uint32_t ignored;
    uint8_t tx_dead;        /**< a TX wait timed out: drop the rest of this reply line */
    uint64_t settle_deadline;
    uint8_t settle_phase;   /**< 0: until sample 0 (dropped), 1: DATA_READY, 2: wait, 3: go */
    uint64_t measure_tick;  /**< when the sensor last entered Measure */
    uint64_t t0;
    uint64_t t_next;
    uint64_t t_check;       /**< when the sensor was last checked (STREAM, then mid-stream) */
    uint64_t t_slot;        /**< start of the last frame slot (after its previous frame) */
    uint8_t sample[2];
    uint8_t frame[5];       /**< the next frame, encoded right after its sample is read */
    uint8_t frame_len;      /**< its length: 3 (PAPER) or 5 (CHECKED) */
    /* sensor state as the firmware last wrote it (checked by the read-back) */
    uint8_t sensor_ok;      /**< DEVID was valid at the last probe */
    uint8_t exp_bw_rate;
    uint8_t exp_power_ctl;
    uint8_t exp_data_format;
    /* counters since power-up */
    uint32_t frames_total;
    uint32_t cmderr;
    uint32_t baudfb;
    uint32_t txto;   /**< TX waits that timed out (STAT? TXTO) */
    uint32_t reinit; /**< sensor re-initialisations after DEVID bad -> good or lost registers */
    volatile uint32_t rxerr; /**< incremented by the board's receive interrupt */
    volatile uint32_t rxovf; /**< incremented by the board's receive interrupt */
} fw_t;

/** Power-up: default configuration, USART at 115200, sensor probed, registers set to their
 *  datasheet defaults, then configured. */
void fw_init(fw_t *fw, const fw_port_t *port, adxl_bus_t bus);
/** Feed one received byte (from the main loop, not from an interrupt). */
void fw_rx_byte(fw_t *fw, uint8_t b);
/** Bytes were lost right before the next byte fed (a USART overrun, a full receive ring): the
 *  line it belongs to is answered ERR 106 instead of executed (from the main loop). */
void fw_rx_lost(fw_t *fw);
/** Run the scheduler once: one stream frame, settle polling, baud-switch timeout. */
void fw_step(fw_t *fw);
/** 1 while a stream is running (settling or sending frames). */
int fw_streaming(const fw_t *fw);

#endif
