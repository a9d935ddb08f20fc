# Software-in-the-loop bench: the real firmware core + ADXL346 driver (firmware/) running on
# the PC against the fake ADXL346, speaking the protocol on a pty. Start it first:
#   make -C firmware sil && firmware/build/host/benchctl-sil --link /tmp/benchctl-sil.tty &
# The SIL's virtual MCU clock models the paper bench's timing (docs/firmware.md), so this
# profile is the paper profile: END FRAMES/TICKS and the planner's predictions agree in every
# pacing mode (the SPI read hides behind one byte under TC, two under B2B) and read mode.
name: sil
description: benchctl firmware (host SIL build, fake ADXL346 at ODR factor 0.972) on a pty
port:
  url: /tmp/benchctl-sil.tty
  baudrate: 115200
  timeout_s: 1.0
  write_timeout_s: 1.0
profile:
  mcu:
    usart_clock_hz: 72.0e6
    spi_clock_source_hz: 72.0e6
    byte_bits: 10.0
    tc_idle_bits: 1.1
    b2b_idle_bits: 0.0
    spi_overlaps_tx: true
    spi_cs_gap_s: 1.0e-6
    sensor_check_interval_s: 0.04
    tick_hz: 1.0e6
    default_baud: 115200
    baud_confirm_timeout_s: 2.0
  sensor:
    odr_clock_factor: 0.972
