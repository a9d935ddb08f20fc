# Peak combs at 3200 Hz ODR: sweep the USART baud over 102000..106000 bit/s so the MCU read
# rate (baud / 33.3 bit times per frame) crosses the sensor's true update rate
# (3200 x 0.972 = 3110.4 Hz); the beat |f_read - f_update| sets the comb spacing in the PSD.
name: baud_sweep
description: ODR 3200 Hz, y axis, pair reads, TC pacing; USART baud 102000..106000 step 400
bench: ../configs/paper_bench.yaml
sweep:
  odr_hz: 3200
  spi_hz: 2250000
  usart_baud: {start: 102000, stop: 106000, step: 400}   # 11 runs
  axis: y
  read_mode: pair
  pacing: tc
capture:
  duration_s: 20     # per run, s
  settle_s: 0.2      # discarded after each reconfiguration, s
