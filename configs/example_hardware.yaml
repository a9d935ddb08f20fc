# A real bench: ADXL346 on an STM32F103 "Blue Pill" running benchctl firmware, streamed over
# USART1 to a USB-serial adapter. Copy this file, adjust the port and the profile numbers you
# measured, then check it with:  benchctl plan campaigns/smoke.yaml --bench configs/<yours>.yaml
name: lab-bench-1
description: ADXL346 + STM32F103 on the optical table, USB-serial adapter on /dev/ttyUSB0

port:
  # Any pyserial URL works here:
  url: /dev/ttyUSB0
  #   url: "hwgrep://0403:6001"            # first port whose USB VID:PID (or name) matches
  #   url: "rfc2217://benchpi.lab:4000"    # adapter shared by an RFC 2217 server (ser2net)
  #   url: "socket://benchpi.lab:4001"     # raw TCP serial bridge (no baud control)
  # baudrate: 115200                       # host baud at open; default: profile.mcu.default_baud
  timeout_s: 1.0                           # one serial read, s
  write_timeout_s: 1.0                     # one serial write, s

profile:
  mcu:
    usart_clock_hz: 72.0e6     # APB2 clock feeding USART1, Hz (HSE 8 MHz x PLL 9)
    spi_clock_source_hz: 72.0e6  # APB2 clock feeding SPI1, Hz (SPI = this / 2^k)
    byte_bits: 10.0            # 8N1 character = 10 bit times
    # Idle bit times per byte while the firmware waits for TC before loading the next byte.
    # Measure: stream at a known baud, count frames for >= 60 s against host time:
    #   tc_idle_bits = baud / (3 x frames_per_s) - byte_bits   (paper bench: 1.1)
    tc_idle_bits: 1.1
    # Same with pacing b2b (TXE back-to-back); ~0 on a healthy board.
    b2b_idle_bits: 0.0
    # The SPI read of the next sample runs while the last byte shifts out (firmware design).
    spi_overlaps_tx: true
    # CS high time + software per SPI transaction, s. Measure with a scope on CS/SCLK.
    spi_cs_gap_s: 1.0e-6
    tick_hz: 1.0e6             # firmware time base in STAT?/END, ticks/s
    default_baud: 115200       # USART baud after reset or a failed baud switch, bit/s
    baud_confirm_timeout_s: 2.0  # a baud switch reverts unless confirmed within this, s
  sensor:
    # True update rate / nominal ODR. Measure: `benchctl run campaigns/odr_sweep.yaml` then
    # `benchctl report`; the effective update rate / ODR is this factor (paper bench: 0.972).
    odr_clock_factor: 0.972
