# CI smoke test on the built-in simulator bench: three short frame-based runs.
name: smoke
description: quick end-to-end check on the default simulator (a few seconds in total)
sweep:
  odr_hz: [100, 3200]
  usart_baud: [115200, 230400]
  axis: y
exclude:
  - {odr_hz: 3200, usart_baud: 115200}   # keep 3 runs: 100@115200, 100@230400, 3200@230400
capture:
  frames: 2000       # per run (~0.5 s at 115200 baud)
  settle_s: 0.05     # s
