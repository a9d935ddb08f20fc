/* STM32F103 board layer (see board.h). */
#include "board.h"

#include "fw_clock.h"
#include "fw_tables.h"
#include "regs.h"

board_info_t board_info;
ring_t board_rx;
fw_t board_fw;

static volatile uint32_t systick_ms = BOARD_MS_START;
static volatile uint32_t systick_wraps;
static uint32_t systick_load;

void SysTick_Handler(void)
{
    uint32_t ms = systick_ms + 1u;
    systick_ms = ms;
    if (ms == 0) systick_wraps++; /* 2^32 ms = 49.7 days */
}

uint32_t board_ms(void) { return systick_ms; }

uint64_t board_micros(void)
{
    uint32_t wraps, ms, val;
    do {
        wraps = systick_wraps;
        ms = systick_ms;
        val = SYST_CVR;
    } while (ms != systick_ms || wraps != systick_wraps);
    uint32_t load = systick_load;
    uint32_t sub = (uint32_t)(((uint64_t)(load - (val & 0xFFFFFFu)) * 1000u) / (load + 1u));
    if (sub > 999u) sub = 999u;
    return fw_clock_micros(wraps, ms, BOARD_MS_START, sub);
}

uint64_t board_ticks(void *ctx)
{
    (void)ctx;
    return board_micros();
}

static int wait_poll(volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t limit_ms,
                     uint32_t gap_cycles)
{
    uint32_t start = systick_ms;
    while ((*reg & mask) != want) {
        if (fw_ms_expired(systick_ms, start, limit_ms)) {
            if ((*reg & mask) == want) return 1; /* one last look after the deadline */
            board_info.wait_timeouts++;
            return 0;
        }
        if (gap_cycles) board_delay_cycles(gap_cycles);
    }
    return 1;
}

int board_wait(volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t limit_ms)
{
    return wait_poll(reg, mask, want, limit_ms, 0);
}

/* clock-ready flags are polled every ~200 cycles (25 us on the HSI): plenty for a 2 ms
 * start-up, and QEMU's -d unimp log of RCC reads stays small */
static int wait_clock(volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t limit_ms)
{
    return wait_poll(reg, mask, want, limit_ms, 200u);
}

/* ---- reset cause and watchdog -------------------------------------------------------------- */

const char *board_reset_cause(void)
{
    uint32_t csr = RCC_CSR;
    board_info.reset_flags = csr;
    RCC_CSR = csr | RCC_CSR_RMVF; /* clear the flags: the next reset reports only itself */
    /* a POR also sets PINRSTF, and every internal reset drives NRST: the pin comes last */
    if (csr & RCC_CSR_IWDGRSTF) return "IWDG";
    if (csr & RCC_CSR_WWDGRSTF) return "WWDG";
    if (csr & RCC_CSR_SFTRSTF) return "SW";
    if (csr & RCC_CSR_LPWRRSTF) return "LPWR";
    if (csr & RCC_CSR_PORRSTF) return "POR";
    if (csr & RCC_CSR_PINRSTF) return "PIN";
    return "NONE"; /* no flag (QEMU: RCC reads 0) */
}

void board_iwdg_init(void)
{
    DBGMCU_CR |= DBGMCU_CR_DBG_IWDG_STOP; /* a debugger halting the core does not reset it */
    IWDG_KR = IWDG_KEY_START;              /* also starts the LSI */
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = BOARD_IWDG_PR;
    IWDG_RLR = BOARD_IWDG_RLR;
    board_wait(&IWDG_SR, IWDG_SR_PVU | IWDG_SR_RVU, 0, BOARD_IWDG_WAIT_MS);
    IWDG_KR = IWDG_KEY_RELOAD;
}

void board_iwdg_refresh(void) { IWDG_KR = IWDG_KEY_RELOAD; }

/* ---- clocks -------------------------------------------------------------------------------- */

uint32_t board_clock_init(void)
{
    board_info.sysclk_hz = 8000000u; /* HSI after reset */
    board_info.hse_ok = 0;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_clock(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY, BOARD_HSE_WAIT_MS)) {
        FLASH_ACR = FLASH_ACR_PRFTBE | FLASH_ACR_LATENCY_2;
        RCC_CFGR = RCC_CFGR_PLLMUL9 | RCC_CFGR_PLLSRC_HSE | RCC_CFGR_PPRE1_DIV2;
        RCC_CR |= RCC_CR_PLLON;
        if (wait_clock(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY, BOARD_PLL_WAIT_MS)) {
            RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_PLL;
            if (wait_clock(&RCC_CFGR, RCC_CFGR_SW_MASK << RCC_CFGR_SWS_SHIFT,
                           RCC_CFGR_SW_PLL << RCC_CFGR_SWS_SHIFT, BOARD_PLL_WAIT_MS)) {
                board_info.sysclk_hz = 72000000u;
                board_info.hse_ok = 1;
                return board_info.sysclk_hz;
            }
        }
    }
    /* fallback: stay on HSI 8 MHz, PLL and HSE off, no flash wait states needed */
    RCC_CFGR &= ~RCC_CFGR_SW_MASK;
    RCC_CR &= ~(RCC_CR_PLLON | RCC_CR_HSEON);
    return board_info.sysclk_hz;
}

void board_systick_init(uint32_t core_hz)
{
    systick_load = core_hz / 1000u - 1u;
    SYST_RVR = systick_load;
    SYST_CVR = 0;
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
}

/* ---- GPIO ---------------------------------------------------------------------------------- */

void board_gpio_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_AFIOEN | RCC_APB2ENR_IOPAEN | RCC_APB2ENR_IOPCEN |
                   RCC_APB2ENR_SPI1EN | RCC_APB2ENR_USART1EN;
    /* output levels and pulls first, so no pin changes level when its mode is set:
     * ODR4 = 1 (CS idles high: no low glitch when PA4 becomes an output), ODR10 = 1 (RX
     * pull-up), ODR6 = 0 (MISO pull-down: DEVID reads 0x00 without a sensor) */
    GPIO_BSRR(GPIOA_BASE) = (1u << 4) | (1u << 10);
    GPIO_BRR(GPIOA_BASE) = 1u << 6;
    /* PA4 NSS: push-pull out 50 MHz (0x3); PA5 SCK, PA7 MOSI: AF push-pull (0xB);
     * PA6 MISO: input with pull-up/-down (0x8, pull-down by ODR6 = 0) */
    uint32_t crl = GPIO_CRL(GPIOA_BASE);
    crl &= ~(0xFFFFu << 16);
    crl |= (0x3u << 16) | (0xBu << 20) | (0x8u << 24) | (0xBu << 28);
    GPIO_CRL(GPIOA_BASE) = crl;
    /* PA9 TX: AF push-pull (0xB); PA10 RX: input with pull-up (0x8, ODR10 = 1) */
    uint32_t crh = GPIO_CRH(GPIOA_BASE);
    crh &= ~(0xFFu << 4);
    crh |= (0xBu << 4) | (0x8u << 8);
    GPIO_CRH(GPIOA_BASE) = crh;
    /* PC13 LED (active low): ODR13 = 0 (on), then push-pull out 2 MHz */
    GPIO_BRR(GPIOC_BASE) = 1u << 13;
    uint32_t crhc = GPIO_CRH(GPIOC_BASE);
    crhc &= ~(0xFu << 20);
    crhc |= 0x2u << 20;
    GPIO_CRH(GPIOC_BASE) = crhc;
}

/* ---- USART1 -------------------------------------------------------------------------------- */

void board_usart_init(uint32_t brr)
{
    ring_init(&board_rx);
    USART1_CR1 = 0;
    USART1_BRR = brr;
    USART1_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER(USART1_IRQN / 32) = 1u << (USART1_IRQN % 32);
}

void USART1_IRQHandler(void)
{
    uint32_t sr = USART1_SR;
    if (sr & (USART_SR_PE | USART_SR_FE | USART_SR_NE | USART_SR_ORE)) board_fw.rxerr++;
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t b = (uint8_t)USART1_DR; /* SR then DR read clears the error flags */
        /* a byte with a framing/noise/parity error poisons its line (ERR 101) */
        if (sr & (USART_SR_PE | USART_SR_FE | USART_SR_NE)) b = 0x00;
        if (!ring_put(&board_rx, b)) board_fw.rxovf++; /* the next byte carries the mark */
        /* overrun: DR held this byte, the one(s) after it were lost in the shift register;
         * the next byte's line is answered ERR 106 (never run with a changed argument) */
        if (sr & USART_SR_ORE) ring_note_loss(&board_rx);
    }
}

void board_usart_rx_flush(void *ctx)
{
    (void)ctx;
    ring_flush(&board_rx);
}

/* ---- SPI1 ---------------------------------------------------------------------------------- */

void board_spi_init(uint32_t div)
{
    SPI1_CR1 = 0;
    SPI1_CR1 = SPI_CR1_CPHA | SPI_CR1_CPOL | SPI_CR1_MSTR | SPI_CR1_SSM | SPI_CR1_SSI |
               (fw_spi_br_bits(div) << SPI_CR1_BR_SHIFT);
    SPI1_CR1 |= SPI_CR1_SPE;
}

int board_spi_set_div(void *ctx, uint32_t div)
{
    (void)ctx;
    int ok = board_wait(&SPI1_SR, SPI_SR_BSY, 0, BOARD_SPI_WAIT_MS);
    board_spi_init(div);
    return ok;
}

/* ---- DWT and delays ------------------------------------------------------------------------ */

void board_dwt_init(void)
{
    DEMCR |= DEMCR_TRCENA;
    DWT_CYCCNT = 0;
    DWT_CTRL |= 1u;
    uint32_t a = DWT_CYCCNT;
    for (volatile int i = 0; i < 16; i++) {
    }
    board_info.dwt_ok = DWT_CYCCNT != a;
}

void board_delay_cycles(uint32_t n)
{
    if (board_info.dwt_ok) {
        uint32_t start = DWT_CYCCNT;
        for (uint32_t i = 0; i < n && DWT_CYCCNT - start < n; i++) {
        }
    } else {
        for (volatile uint32_t i = 0; i < n / 4u + 1u; i++) {
        }
    }
}

#ifndef BOARD_QEMU
int board_usart_set_brr(void *ctx, uint32_t brr)
{
    (void)ctx;
    int ok = board_wait(&USART1_SR, USART_SR_TC, USART_SR_TC, BOARD_TX_WAIT_MS);
    USART1_BRR = brr;
    return ok;
}

void board_usart_put(void *ctx, uint8_t b)
{
    (void)ctx;
    USART1_DR = b;
}

int board_usart_wait(void *ctx, fw_pacing_t p)
{
    (void)ctx;
    uint32_t flag = p == FW_PACING_TC ? USART_SR_TC : USART_SR_TXE;
    return board_wait(&USART1_SR, flag, flag, BOARD_TX_WAIT_MS);
}

/* a timed-out wait abandons the transaction (CS high, rx[] invalid): never a stale byte */
int board_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    (void)ctx;
    int ok = 1;
    GPIO_BRR(GPIOA_BASE) = 1u << 4; /* CS low */
    for (uint32_t i = 0; i < n && ok; i++) {
        ok = board_wait(&SPI1_SR, SPI_SR_TXE, SPI_SR_TXE, BOARD_SPI_WAIT_MS);
        if (!ok) break;
        SPI1_DR = tx[i];
        ok = board_wait(&SPI1_SR, SPI_SR_RXNE, SPI_SR_RXNE, BOARD_SPI_WAIT_MS);
        if (ok) rx[i] = (uint8_t)SPI1_DR;
    }
    if (!board_wait(&SPI1_SR, SPI_SR_BSY, 0, BOARD_SPI_WAIT_MS)) ok = 0;
    if (!ok) (void)SPI1_DR; /* a late byte must not be read by the next transaction */
    GPIO_BSRR(GPIOA_BASE) = 1u << 4; /* CS high; t_CS,DIS >= 150 ns before the next */
    board_delay_cycles(12);
    return ok;
}

void board_fatal(void)
{
    SCB_AIRCR = SCB_AIRCR_RESET;
    for (;;) {
    }
}
#endif
