/* Register model of the board's host test (tests/test_board.c): board/stm32f103/board.c is
 * compiled with `-include tests/board_model.h`, so every REG32(addr) is a cell of the model
 * instead of a memory-mapped register. The peripherals (USART1, SPI1, GPIOA) run in a thread
 * of their own, as the silicon runs beside the core: the firmware's bounded waits poll the
 * cells exactly as they poll the registers. */
#ifndef BOARD_MODEL_H
#define BOARD_MODEL_H

#include <stdint.h>

/** The model's cell of the register at addr (created on first use, 0). */
volatile uint32_t *hw_cell(uint32_t addr);

#define REG32(addr) (*hw_cell(addr))

#endif
