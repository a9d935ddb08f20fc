# How the read/update mismatch biases the noise coefficients (docs/analysis/mismatch.md).
# One true noise (configs/mismatch_bench.yaml: white 290 µg/√Hz, random walk 5000 µg/√s on x and
# y), read at f_r/f_u from 0.28 to 5.9 (f_r = baud / 33.3 bit times, f_u = 0.972 x ODR):
#   ODR 3200 @  28800 baud: f_r/f_u 0.278 (skip: 3.6 updates per frame)
#   ODR 3200 @  57600 baud: 0.556 (skip)          ODR 3200 @ 103600 baud: 1.0002 (near-synchronous)
#   ODR  800 @  57600 baud: 2.22 (hold)           ODR  800 @ 153600 baud: 5.93 (hold)
# x carries the paper's read-synchronous pulse (interference on), y none (off); pair reads tear
# (both axes sit on the 0x00/0xFF boundary), burst reads cannot.
name: mismatch
description: read/update mismatch law; 5 ODR x baud settings (f_r/f_u 0.28 ... 5.9) x axis (x interference on, y off) x pair/burst
bench: ../configs/mismatch_bench.yaml
sweep:
  odr_hz: [3200, 3200, 3200, 800, 800]
  usart_baud: [28800, 57600, 103600, 57600, 153600]
  spi_hz: 2250000
  axis: [x, y]
  read_mode: [pair, burst]
  pacing: tc
zip:
  - [odr_hz, usart_baud]        # five settings, not a 5 x 5 grid
capture:
  duration_s: 60     # per run, s: 52 000 … 277 000 frames (K to ≈ 7 %)
  settle_s: 0.2
analysis:
  nperseg: 4096      # ≥ 12 Welch segments at the slowest frame rate (865 Hz)
