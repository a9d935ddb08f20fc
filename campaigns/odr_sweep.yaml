# The three configurations of the published table (y axis, pair reads, TC pacing):
#   ODR 25 Hz @ 57600 baud  -> ~42000 payload bit/s, ~72 repeats per update
#   ODR 25 Hz @ 19200 baud  -> ~14000 bit/s, ~24 repeats
#   ODR 100 Hz @ 19200 baud -> ~14000 bit/s, ~6 repeats
# actual update rate = received bits/s / (24 x repeats) = 24.3 / 24.3 / 97.2 Hz.
name: odr_sweep
description: published ODR/baud table; 120 s per run for robust repeat statistics
bench: ../configs/paper_bench.yaml
sweep:
  odr_hz: [25, 25, 100]
  usart_baud: [57600, 19200, 19200]
  spi_hz: 2250000
  axis: y
  read_mode: pair
  pacing: tc
zip:
  - [odr_hz, usart_baud]     # three runs, not a 2 x 3 grid
capture:
  duration_s: 120    # per run, s (~2900 sensor updates at 24.3 Hz)
  settle_s: 0.5      # s
