/* Host test of the STM32F103 board layer (board/stm32f103/board.c) against a register model:
 * the reset-cause priority, the watchdog set-up (DBG_IWDG_STOP), the receive interrupt (an
 * overrun marks the next byte), the TC wait before a BRR write and the SPI transaction (CS
 * low around the bytes, BSY clear before CS goes high). Built with -D_POSIX_C_SOURCE=200809L
 * -include tests/board_model.h (Makefile: build/host/test_board).
 *
 * Every REG32 access of board.c calls hw_cell() at the moment of the access, so the rules are
 * checked there, in the firmware's own thread and program order: a BRR write must find TC
 * set, CS may go high only with BSY clear, SPI DR is touched only with CS low. What takes
 * time on the silicon (a character leaving the line, an SPI byte, BSY's tail) is a thread of
 * its own (hw_thread): the firmware's bounded waits poll the status cells through a pointer,
 * as they poll the registers, until that thread sets the flag. A rule a mutant breaks is
 * seen whatever the scheduling; the correct code cannot break one. */
#include <pthread.h>
#include <stdlib.h>
#include <time.h>

#include "board.h"
#include "board_model.h"
#include "harness.h"
#include "regs.h"

void USART1_IRQHandler(void); /* board.c: the vector table names it */

/* ---- the cells ------------------------------------------------------------------------- */

#define N_CELLS 64
static struct {
    uint32_t addr;
    volatile uint32_t value;
} cells[N_CELLS];
static int n_cells;
static pthread_mutex_t cells_lock = PTHREAD_MUTEX_INITIALIZER;

static volatile uint32_t *cell(uint32_t addr)
{
    pthread_mutex_lock(&cells_lock);
    volatile uint32_t *p = 0;
    for (int i = 0; i < n_cells && !p; i++)
        if (cells[i].addr == addr) p = &cells[i].value;
    if (!p) {
        if (n_cells == N_CELLS) abort();
        cells[n_cells].addr = addr;
        cells[n_cells].value = 0;
        p = &cells[n_cells++].value;
    }
    pthread_mutex_unlock(&cells_lock);
    return p;
}

static uint32_t ld(volatile uint32_t *c) { return __atomic_load_n((uint32_t *)c, __ATOMIC_SEQ_CST); }
static void st(volatile uint32_t *c, uint32_t v) { __atomic_store_n((uint32_t *)c, v, __ATOMIC_SEQ_CST); }
static void set_bits(volatile uint32_t *c, uint32_t m) { __atomic_or_fetch((uint32_t *)c, m, __ATOMIC_SEQ_CST); }
static void clear_bits(volatile uint32_t *c, uint32_t m) { __atomic_and_fetch((uint32_t *)c, ~m, __ATOMIC_SEQ_CST); }
/** Take a write: the cell back to idle unless the firmware wrote it again meanwhile. */
static int take(volatile uint32_t *c, uint32_t seen, uint32_t idle)
{
    return __atomic_compare_exchange_n((uint32_t *)c, &seen, idle, 0, __ATOMIC_SEQ_CST,
                                       __ATOMIC_SEQ_CST);
}

static uint64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

#define USART_SR_ADDR (USART1_BASE + 0x00)
#define USART_DR_ADDR (USART1_BASE + 0x04)
#define USART_BRR_ADDR (USART1_BASE + 0x08)
#define SPI_SR_ADDR (SPI1_BASE + 0x08)
#define SPI_DR_ADDR (SPI1_BASE + 0x0C)
#define GPIOA_BSRR_ADDR (GPIOA_BASE + 0x10)
#define GPIOA_BRR_ADDR (GPIOA_BASE + 0x14)

#define DR_IDLE 0xDEAD0000u      /* USART DR as the model leaves it: no byte written */
#define SPI_RX_MARK 0xA5000000u  /* SPI DR as the model leaves it: the received byte | mark */
#define USART_BYTE_NS 300000u    /* one character on the line */
#define SPI_BYTE_NS 200000u      /* one byte on SPI, then RXNE */
#define SPI_BSY_TAIL_NS 5000000u /* BSY stays set this long after RXNE (the last clock edge) */

static volatile struct {
    int run;
    /* the firmware thread's view (hw_cell) */
    unsigned brr_while_busy;     /* BRR writes while TC = 0 */
    unsigned spi_dr_cs_high;     /* SPI DR accesses with CS high */
    unsigned cs_high_while_busy; /* CS high while SPI BSY */
    unsigned cs_edges;
    int cs_low;
    uint32_t pending;            /* a GPIOA BSRR/BRR write to look at on the next access */
    int pending_busy;            /* SPI BSY when it was made */
    /* the peripheral thread's */
    int tx_busy;
    uint64_t tx_done_ns;
    unsigned tx_bytes;
    int spi_busy;
    uint64_t spi_rxne_ns, spi_bsy_ns;
    unsigned spi_bytes;
    uint8_t last_tx;
} hw;

/** The GPIOA write of the previous access: its value is in the cell by now. */
static void commit(void)
{
    if (!hw.pending) return;
    volatile uint32_t *c = cell(hw.pending);
    uint32_t v = ld(c);
    st(c, 0);
    if (v & (1u << 4)) {
        hw.cs_edges++;
        if (hw.pending == GPIOA_BSRR_ADDR) { /* CS high */
            if (hw.pending_busy) hw.cs_high_while_busy++;
            hw.cs_low = 0;
        } else {
            hw.cs_low = 1;
        }
    }
    hw.pending = 0;
}

volatile uint32_t *hw_cell(uint32_t addr)
{
    commit();
    switch (addr) {
    case USART_DR_ADDR: clear_bits(cell(USART_SR_ADDR), USART_SR_TC); break;
    case USART_BRR_ADDR: /* board.c only ever writes BRR */
        if (!(ld(cell(USART_SR_ADDR)) & USART_SR_TC)) hw.brr_while_busy++;
        break;
    case SPI_DR_ADDR: /* a read takes the byte, a write starts the next: RXNE clear either way */
        clear_bits(cell(SPI_SR_ADDR), SPI_SR_RXNE);
        if (!hw.cs_low) hw.spi_dr_cs_high++;
        break;
    case GPIOA_BSRR_ADDR:
    case GPIOA_BRR_ADDR:
        hw.pending = addr;
        hw.pending_busy = (ld(cell(SPI_SR_ADDR)) & SPI_SR_BSY) != 0;
        break;
    default: break;
    }
    return cell(addr);
}

/** Time on the silicon: a character leaves the line, an SPI byte shifts, BSY's tail ends. */
static void *hw_thread(void *arg)
{
    (void)arg;
    volatile uint32_t *usr = cell(USART_SR_ADDR), *udr = cell(USART_DR_ADDR);
    volatile uint32_t *ssr = cell(SPI_SR_ADDR), *sdr = cell(SPI_DR_ADDR);
    while (hw.run) {
        uint32_t u = ld(udr), s = ld(sdr);
        uint64_t t = now_ns();
        if (u != DR_IDLE && take(udr, u, DR_IDLE)) { /* a character written */
            hw.tx_busy = 1;
            hw.tx_done_ns = t + USART_BYTE_NS;
            hw.tx_bytes++;
        }
        if ((s & 0xFF000000u) != SPI_RX_MARK && take(sdr, s, SPI_RX_MARK | 0xFFu)) {
            hw.spi_bytes++; /* a byte written to SPI DR */
            hw.last_tx = (uint8_t)s;
            hw.spi_busy = 1;
            hw.spi_rxne_ns = t + SPI_BYTE_NS;
            hw.spi_bsy_ns = hw.spi_rxne_ns + SPI_BSY_TAIL_NS;
            set_bits(ssr, SPI_SR_BSY);
        }
        if (hw.tx_busy && t >= hw.tx_done_ns) {
            hw.tx_busy = 0;
            set_bits(usr, USART_SR_TC);
        }
        if (hw.spi_busy && hw.spi_rxne_ns && t >= hw.spi_rxne_ns) {
            hw.spi_rxne_ns = 0;
            st(sdr, SPI_RX_MARK | (uint8_t)~hw.last_tx); /* the sensor answers ~tx */
            set_bits(ssr, SPI_SR_RXNE);
        }
        if (hw.spi_busy && !hw.spi_rxne_ns && t >= hw.spi_bsy_ns) {
            hw.spi_busy = 0;
            clear_bits(ssr, SPI_SR_BSY);
        }
    }
    return 0;
}

/* ---- reset cause and watchdog (single-threaded) ------------------------------------------ */

static void test_reset_cause(void)
{
    static const struct {
        uint32_t flags;
        const char *cause;
    } cases[] = {
        {RCC_CSR_PORRSTF | RCC_CSR_PINRSTF, "POR"}, /* a power-on also sets PINRSTF */
        {RCC_CSR_IWDGRSTF | RCC_CSR_PINRSTF, "IWDG"}, /* every internal reset drives NRST */
        {RCC_CSR_WWDGRSTF | RCC_CSR_PINRSTF, "WWDG"},
        {RCC_CSR_SFTRSTF | RCC_CSR_PINRSTF, "SW"},
        {RCC_CSR_LPWRRSTF | RCC_CSR_PINRSTF, "LPWR"},
        {RCC_CSR_PINRSTF, "PIN"},
        {RCC_CSR_IWDGRSTF | RCC_CSR_PORRSTF | RCC_CSR_PINRSTF, "IWDG"},
        {RCC_CSR_SFTRSTF | RCC_CSR_PORRSTF | RCC_CSR_PINRSTF, "SW"},
        {RCC_CSR_LPWRRSTF | RCC_CSR_PORRSTF | RCC_CSR_PINRSTF, "LPWR"},
        {0, "NONE"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        RCC_CSR = cases[i].flags | 0x0Cu; /* LSI bits, not flags */
        CHECK_STR(board_reset_cause(), cases[i].cause);
        CHECK_EQ(board_info.reset_flags, cases[i].flags | 0x0Cu);
        CHECK(RCC_CSR & RCC_CSR_RMVF); /* cleared: the next reset reports only itself */
    }
    /* the documented priority, every pair (docs/firmware.md: IWDG, WWDG, SW, LPWR, POR, PIN) */
    static const struct {
        uint32_t flag;
        const char *cause;
    } order[] = {{RCC_CSR_IWDGRSTF, "IWDG"}, {RCC_CSR_WWDGRSTF, "WWDG"}, {RCC_CSR_SFTRSTF, "SW"},
                 {RCC_CSR_LPWRRSTF, "LPWR"}, {RCC_CSR_PORRSTF, "POR"}, {RCC_CSR_PINRSTF, "PIN"}};
    for (size_t i = 0; i < 6; i++)
        for (size_t j = i; j < 6; j++) {
            RCC_CSR = order[i].flag | order[j].flag;
            CHECK_STR(board_reset_cause(), order[i].cause);
        }
}

static void test_iwdg_init(void)
{
    DBGMCU_CR = 0x3u; /* other debug bits are kept */
    board_iwdg_init();
    CHECK_EQ(DBGMCU_CR, 0x3u | DBGMCU_CR_DBG_IWDG_STOP);
    CHECK_EQ(IWDG_PR, BOARD_IWDG_PR);
    CHECK_EQ(IWDG_RLR, BOARD_IWDG_RLR);
    CHECK_EQ(IWDG_KR, IWDG_KEY_RELOAD);
}

/* ---- the receive interrupt (single-threaded) ---------------------------------------------- */

static void rx_irq(uint32_t sr, uint8_t b)
{
    USART1_SR = sr;
    USART1_DR = b;
    USART1_IRQHandler();
}

static void test_rx_irq(void)
{
    ring_init(&board_rx);
    board_fw.rxerr = board_fw.rxovf = 0;
    rx_irq(USART_SR_RXNE, 'A');
    rx_irq(USART_SR_RXNE | USART_SR_ORE, 'B'); /* DR held B, the byte after it was lost */
    rx_irq(USART_SR_RXNE, 'C');
    rx_irq(USART_SR_RXNE | USART_SR_FE, 'D'); /* framing error: poisons its line */
    CHECK_EQ(ring_get(&board_rx), 'A');
    CHECK_EQ(ring_get(&board_rx), 'B');
    CHECK_EQ(ring_get(&board_rx), 'C' | RING_LOST);
    CHECK_EQ(ring_get(&board_rx), 0x00);
    CHECK_EQ(ring_get(&board_rx), -1);
    CHECK_EQ(board_fw.rxerr, 2);
    /* a full ring drops the byte and marks the next one stored */
    for (unsigned i = 0; i < RING_SIZE; i++) rx_irq(USART_SR_RXNE, 'x');
    rx_irq(USART_SR_RXNE, 'y');
    CHECK_EQ(board_fw.rxovf, 1);
    for (unsigned i = 0; i < RING_SIZE; i++) ring_get(&board_rx);
    rx_irq(USART_SR_RXNE, 'z');
    CHECK_EQ(ring_get(&board_rx), 'z' | RING_LOST);
}

/* ---- USART and SPI against the peripheral thread ------------------------------------------ */

static void test_set_brr_waits_for_tc(void)
{
    for (int i = 0; i < 20; i++) {
        uint32_t brr = i % 2 ? 0x271u : 0x4E2u;
        board_usart_put(0, (uint8_t)('0' + i));
        CHECK(board_usart_set_brr(0, brr));
        CHECK_EQ(USART1_BRR, brr);
    }
    uint64_t t = now_ns();
    while (hw.tx_bytes < 20 && now_ns() - t < 2000000000u) {
    }
    CHECK_EQ(hw.tx_bytes, 20);
    CHECK_EQ(hw.brr_while_busy, 0);
}

static void test_spi_xfer(void)
{
    static const uint8_t tx[3] = {0xF2, 0x00, 0x00};
    uint8_t rx[3] = {0, 0, 0};
    for (int k = 0; k < 10; k++) {
        CHECK(board_spi_xfer(0, tx, rx, 3));
        CHECK_EQ(rx[0], 0x0D);
        CHECK_EQ(rx[1], 0xFF);
        CHECK_EQ(rx[2], 0xFF);
    }
    CHECK(board_spi_set_div(0, 32)); /* waits for BSY clear too */
    commit();
    CHECK_EQ(hw.spi_bytes, 30);
    CHECK_EQ(hw.spi_dr_cs_high, 0);
    CHECK_EQ(hw.cs_edges, 20);
    CHECK_EQ(hw.cs_high_while_busy, 0); /* BSY was clear each time CS went high */
    CHECK_EQ(board_info.wait_timeouts, 0);
}

int main(void)
{
    test_reset_cause();
    test_iwdg_init();
    test_rx_irq();
    USART1_DR = DR_IDLE;
    SPI1_DR = SPI_RX_MARK | 0xFFu;
    USART1_SR = USART_SR_TXE | USART_SR_TC;
    SPI1_SR = SPI_SR_TXE;
    hw.spi_dr_cs_high = hw.brr_while_busy = 0; /* the set-up above is not the firmware's */
    hw.run = 1;
    pthread_t th;
    if (pthread_create(&th, 0, hw_thread, 0)) return 2;
    test_set_brr_waits_for_tc();
    test_spi_xfer();
    hw.run = 0;
    pthread_join(th, 0);
    return h_summary();
}
