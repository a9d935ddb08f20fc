/* QEMU build pieces (see qemu.h). */
#ifdef BOARD_QEMU
#include "qemu.h"

#include "board.h"
#include "fake_adxl346.h"
#include "regs.h"
#include "uart_model.h"

static fake_adxl_t sensor;
static uart_model_t uart;
static uint32_t usart_clk;

static uint64_t now_ns(void *ctx)
{
    (void)ctx;
    return board_micros() * 1000u;
}

static uint64_t now_ps(void) { return board_micros() * 1000000u; }

adxl_bus_t qemu_sensor_bus(void)
{
    fake_adxl_init(&sensor, now_ns, 0, 1);
    adxl_bus_t bus = {fake_adxl_xfer, &sensor};
    return bus;
}

void qemu_port_init(fw_port_t *port)
{
    usart_clk = port->usart_clk_hz;
    uart_model_init(&uart, 625, usart_clk);
}

void board_usart_put(void *ctx, uint8_t b)
{
    (void)ctx;
    USART1_DR = b;
    uart_model_put(&uart, now_ps());
}

void board_usart_wait(void *ctx, fw_pacing_t p)
{
    (void)ctx;
    for (uint32_t i = 0; i < BOARD_WAIT_LIMIT && !(USART1_SR & USART_SR_TXE); i++) {
    }
    uint64_t t = uart_model_ready(&uart, now_ps(), p);
    for (uint32_t i = 0; i < 50u * BOARD_WAIT_LIMIT && now_ps() < t; i++) {
    }
}

void board_usart_set_brr(void *ctx, uint32_t brr)
{
    (void)ctx;
    USART1_BRR = brr; /* stored, ignored by QEMU */
    uart_model_set_brr(&uart, brr, usart_clk);
}

/* the SPI path is not used: the fake sensor is wired directly */
void board_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    fake_adxl_xfer(ctx, tx, rx, n);
}

static void semihost_exit(const uint32_t *block)
{
    register uint32_t r0 __asm("r0") = 0x20; /* SYS_EXIT_EXTENDED */
    register const uint32_t *r1 __asm("r1") = block;
    __asm volatile("bkpt 0xab" : : "r"(r0), "r"(r1) : "memory");
}

void board_fatal(void)
{
    static const uint32_t block[2] = {0x20026u, 3u}; /* ADP_Stopped_ApplicationExit, status 3 */
    semihost_exit(block);
    for (;;) {
    }
}
#endif
