# Which mechanism makes the comb? read_mode x a few bauds at 3200 Hz ODR on the paper bench.
# Torn reads need pair reads (two single-byte SPI transactions); burst reads cannot tear.
# Read-synchronous interference (the bench profile's coupling:) puts a comb into the sample
# PSD in both modes. The report's "comb mechanism" verdict compares the two read modes
# (docs/analysis/comb.md, benchctl/report/compute/mechanism.py).
name: mechanism
description: ODR 3200 Hz, y axis (crosses the 0x00/0xFF byte boundary), pair vs burst reads
bench: ../configs/paper_bench.yaml
sweep:
  odr_hz: 3200
  spi_hz: 2250000
  usart_baud: [102800, 104200, 105400]
  axis: y
  read_mode: [pair, burst]
  pacing: tc
capture:
  duration_s: 60     # per run, s: combs at beats below 1 Hz need a fine resolution
  settle_s: 0.2
