# The three configurations of the published table (y axis, pair reads, TC pacing); its
# figures are the expect: block below (benchctl report --check judges them).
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
expect:   # the published table; its actual update rate = payload bit/s / (24 x repeats)
  - {odr_hz: 25, usart_baud: 57600, metric: payload_rate, value: 42000, tolerance_pct: 2}
  - {odr_hz: 25, usart_baud: 57600, metric: repeats, value: 72, tolerance_pct: 2}
  - {odr_hz: 25, usart_baud: 57600, metric: actual_update_rate, value: 24.31, tolerance_pct: 2}
  - {odr_hz: 25, usart_baud: 19200, metric: payload_rate, value: 14000, tolerance_pct: 2}
  - {odr_hz: 25, usart_baud: 19200, metric: repeats, value: 24, tolerance_pct: 2}
  - {odr_hz: 25, usart_baud: 19200, metric: actual_update_rate, value: 24.31, tolerance_pct: 2}
  - {odr_hz: 100, usart_baud: 19200, metric: payload_rate, value: 14000, tolerance_pct: 2}
  - {odr_hz: 100, usart_baud: 19200, metric: repeats, value: 6, tolerance_pct: 2}
  - {odr_hz: 100, usart_baud: 19200, metric: actual_update_rate, value: 97.22, tolerance_pct: 2}
