# The mismatch campaign's bench (campaigns/mismatch.yaml, docs/analysis/mismatch.md): the paper
# bench's timing with ONE true noise configuration on x and y — white 290 µg/√Hz (IEEE N =
# 205 µg/√Hz) + random walk K 5000 µg/√s (large, so that a 60 s run resolves K) — both axes level
# at 0 g without offset (both cross the 0x00/0xFF byte boundary: pair reads tear on both).
# Interference ON on x (the paper's 15 mg point-sampled 16 µs pulse at each SPI read), OFF on y.
name: mismatch
description: paper bench timing, simulated; x and y white 290 µg/√Hz + random walk 5000 µg/√s; read-synchronous pulse on x only
port:
  url: "sim://mismatch?config={config_dir}/mismatch_bench.yaml"
  baudrate: 115200
  timeout_s: 1.0
  write_timeout_s: 1.0
profile:
  mcu:
    usart_clock_hz: 72.0e6      # USART1 on APB2; BRR = round(72 MHz / baud)
    spi_clock_source_hz: 72.0e6 # SPI1 on APB2; SPI = 72 MHz / 2^k
    byte_bits: 10.0             # 8N1 character
    tc_idle_bits: 1.1           # idle bit times per byte waiting for TC (pacing TC): 11.1 per byte
    b2b_idle_bits: 0.0          # back-to-back bytes (pacing B2B)
    spi_overlaps_tx: true       # next sample's SPI read overlaps the last byte
    spi_cs_gap_s: 1.0e-6        # CS high + software per SPI transaction
    tick_hz: 1.0e6              # MCU time base of STAT?/END TICKS
    default_baud: 115200
    baud_confirm_timeout_s: 2.0
  sensor:
    odr_clock_factor: 0.972     # true update rate / nominal ODR (2.8 % slow)
  coupling:                     # read-synchronous interference (docs/simulator.md: hypothesis)
    pulses:
      - event: spi_read         # each frame's SPI sample read ...
        offset_s: 0.0           # ... from its start ...
        duration_s: 16.0e-6     # ... for 16 us ...
        amplitude_ug: {x: 15000.0, y: 0.0, z: 0.0}   # ... adds 15 mg, on x only ...
        mode: point             # ... seen at the update instant (bypasses averaging)
simulator:
  seed: 0
  sensor:
    devid: 0xE6
    orientation_g: {x: 0.0, y: 0.0, z: 1.0}     # level: x and y ~ 0 g cross 0x00/0xFF
    offset_lsb: {x: 0.0, y: 0.0, z: 0.0}        # x and y alike
    sensitivity_error: {x: 0.0, y: 0.0, z: 0.0}
    wakeup_s: 0.0011
    low_power_noise_factor: 1.5
    noise_corner_odr_hz: 100.0  # below 100 Hz ODR the noise rms in LSB stays at 100 Hz's
    block_updates: 65536
    noise:                      # the truth the campaign is checked against
      x: {white_ug_rthz: 290.0, random_walk_ug_rts: 5000.0}
      y: {white_ug_rthz: 290.0, random_walk_ug_rts: 5000.0}
      z: {white_ug_rthz: 430.0}
  mcu:
    command_latency_s: 5.0e-5
    mismatch_framing_error_p: 0.5
    first_sample_wait_periods: 2.2222222222222223  # 20/9: sample 1 is there even 10 % slow
  host:
    byte_bits: 10.0
    in_waiting_max: 4096
    buffer_bytes: 1048576
  firmware: {name: benchctl-sim, version: 1.0.0, build: "2026-12-13", board: sim-mismatch}
  faults: {}
