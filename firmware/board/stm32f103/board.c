/* STM32F103 board layer (see board.h). */
#include "board.h"

#include "fw_tables.h"
#include "regs.h"

board_info_t board_info;
ring_t board_rx;
fw_t board_fw;

static volatile uint32_t systick_ms;
static uint32_t systick_load;

static int wait_bounded(volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t limit)
{
    for (uint32_t i = 0; i < limit; i++)
        if ((*reg & mask) == want) return 1;
    board_info.wait_timeouts++;
    return 0;
}

static int wait_clock(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    return wait_bounded(reg, mask, want, BOARD_CLOCK_WAIT_LIMIT);
}

static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    for (uint32_t i = 0; i < BOARD_WAIT_LIMIT; i++)
        if ((*reg & mask) == want) return 1;
    board_info.wait_timeouts++;
    return 0;
}

uint32_t board_clock_init(void)
{
    board_info.sysclk_hz = 8000000u; /* HSI after reset */
    board_info.hse_ok = 0;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_clock(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) {
        FLASH_ACR = FLASH_ACR_PRFTBE | FLASH_ACR_LATENCY_2;
        RCC_CFGR = RCC_CFGR_PLLMUL9 | RCC_CFGR_PLLSRC_HSE | RCC_CFGR_PPRE1_DIV2;
        RCC_CR |= RCC_CR_PLLON;
        if (wait_clock(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
            RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_PLL;
            if (wait_clock(&RCC_CFGR, RCC_CFGR_SW_MASK << RCC_CFGR_SWS_SHIFT,
                         RCC_CFGR_SW_PLL << RCC_CFGR_SWS_SHIFT)) {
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

void board_gpio_init(void)
{
    RCC_APB2ENR |= RCC_APB2ENR_AFIOEN | RCC_APB2ENR_IOPAEN | RCC_APB2ENR_IOPCEN |
                   RCC_APB2ENR_SPI1EN | RCC_APB2ENR_USART1EN;
    /* PA4 NSS: push-pull out 50 MHz (0x3); PA5 SCK, PA7 MOSI: AF push-pull (0xB);
     * PA6 MISO: floating input (0x4) */
    uint32_t crl = GPIO_CRL(GPIOA_BASE);
    crl &= ~(0xFFFFu << 16);
    crl |= (0x3u << 16) | (0xBu << 20) | (0x4u << 24) | (0xBu << 28);
    GPIO_CRL(GPIOA_BASE) = crl;
    GPIO_BSRR(GPIOA_BASE) = 1u << 4; /* CS high (idle) */
    /* PA9 TX: AF push-pull (0xB); PA10 RX: input with pull-up (0x8, ODR10 = 1) */
    uint32_t crh = GPIO_CRH(GPIOA_BASE);
    crh &= ~(0xFFu << 4);
    crh |= (0xBu << 4) | (0x8u << 8);
    GPIO_CRH(GPIOA_BASE) = crh;
    GPIO_BSRR(GPIOA_BASE) = 1u << 10;
    /* PC13 LED (active low): push-pull out 2 MHz, on */
    uint32_t crhc = GPIO_CRH(GPIOC_BASE);
    crhc &= ~(0xFu << 20);
    crhc |= 0x2u << 20;
    GPIO_CRH(GPIOC_BASE) = crhc;
    GPIO_BRR(GPIOC_BASE) = 1u << 13;
}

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
        if (!ring_put(&board_rx, b)) board_fw.rxovf++;
    }
}

void board_spi_init(uint32_t div)
{
    SPI1_CR1 = 0;
    SPI1_CR1 = SPI_CR1_CPHA | SPI_CR1_CPOL | SPI_CR1_MSTR | SPI_CR1_SSM | SPI_CR1_SSI |
               (fw_spi_br_bits(div) << SPI_CR1_BR_SHIFT);
    SPI1_CR1 |= SPI_CR1_SPE;
}

void board_spi_set_div(void *ctx, uint32_t div)
{
    (void)ctx;
    wait_set(&SPI1_SR, SPI_SR_BSY, 0);
    board_spi_init(div);
}

void board_systick_init(uint32_t core_hz)
{
    systick_load = core_hz / 1000u - 1u;
    SYST_RVR = systick_load;
    SYST_CVR = 0;
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
}

void SysTick_Handler(void) { systick_ms++; }

uint64_t board_micros(void)
{
    uint32_t ms, val;
    do {
        ms = systick_ms;
        val = SYST_CVR;
    } while (ms != systick_ms);
    uint32_t sub = (uint32_t)(((uint64_t)(systick_load - (val & 0xFFFFFFu)) * 1000u) / (systick_load + 1u));
    return (uint64_t)ms * 1000u + sub;
}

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

uint64_t board_ticks(void *ctx)
{
    (void)ctx;
    return board_micros();
}

#ifndef BOARD_QEMU
void board_usart_set_brr(void *ctx, uint32_t brr)
{
    (void)ctx;
    wait_set(&USART1_SR, USART_SR_TC, USART_SR_TC);
    USART1_BRR = brr;
}

void board_usart_put(void *ctx, uint8_t b)
{
    (void)ctx;
    USART1_DR = b;
}

void board_usart_wait(void *ctx, fw_pacing_t p)
{
    (void)ctx;
    uint32_t flag = p == FW_PACING_TC ? USART_SR_TC : USART_SR_TXE;
    wait_set(&USART1_SR, flag, flag);
}

void board_spi_xfer(void *ctx, const uint8_t *tx, uint8_t *rx, uint32_t n)
{
    (void)ctx;
    GPIO_BRR(GPIOA_BASE) = 1u << 4; /* CS low */
    for (uint32_t i = 0; i < n; i++) {
        wait_set(&SPI1_SR, SPI_SR_TXE, SPI_SR_TXE);
        SPI1_DR = tx[i];
        wait_set(&SPI1_SR, SPI_SR_RXNE, SPI_SR_RXNE);
        rx[i] = (uint8_t)SPI1_DR;
    }
    wait_set(&SPI1_SR, SPI_SR_BSY, 0);
    GPIO_BSRR(GPIOA_BASE) = 1u << 4; /* CS high; t_CS,DIS >= 150 ns before the next */
    board_delay_cycles(12);
}

void board_fatal(void)
{
    SCB_AIRCR = SCB_AIRCR_RESET;
    for (;;) {
    }
}
#endif
