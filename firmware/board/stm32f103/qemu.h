/* QEMU stm32vldiscovery pieces of the BOARD_QEMU build: the fake ADXL346 in place of SPI
 * (QEMU's SPI reads 0), USART transmit timing from uart_model.h (QEMU's USART sends at once),
 * and semihosting exit on a fatal fault. */
#ifndef QEMU_H
#define QEMU_H

#include "fw.h"

#define QEMU_SYSCLK_HZ 24000000u

adxl_bus_t qemu_sensor_bus(void);
void qemu_port_init(fw_port_t *port);

#endif
