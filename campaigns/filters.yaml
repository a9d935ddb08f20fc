# Noise-reduction filters measured (docs/analysis/filters.md): one hour of the
# x axis at ODR 100 Hz read at 19200 baud (~576 frames/s, ~6 frames per sensor update, the
# published configuration) on a simulated bench with every IEEE 952 term and a spectral line
# (configs/noise_bench.yaml: white 290 µg/√Hz, flicker B 50 µg, random walk K 10 µg/√s,
# 7.5 Hz 300 µg tone). Each filter below is applied to the decoded (torn-repaired) samples of
# the run and analysed like the raw record (PSD, ADEV with CIs, N/B/K fits), next to it.
# Filter parameters are in samples of the record, i.e. at the frame rate (~576 Hz), where
# each sensor update is held for ~6 frames: the wavelet filters take sigma per level (the
# finest details of a held record are mostly 0), and the predictors partly learn the hold.
name: filters
description: RLS, LMS, Kalman and wavelet filters on white + flicker + random walk + a tone
bench: ../configs/noise_bench.yaml
sweep:
  odr_hz: 100
  usart_baud: 19200
  spi_hz: 2250000
  axis: x
  read_mode: burst   # no torn reads: the filters see the sensor's own noise
  pacing: tc
capture:
  duration_s: 3600   # per run, s (~2.1 M frames; K needs long records)
  settle_s: 0.5      # s
analysis:
  tau_grid: dense
  tau_per_decade: 8
  fit_terms: [Q, N, B, K]
  filters:
    - name: kalman       # random-walk model, q = K²/fs and r = N²·fs from this run's own fit
      from_fit: true
    - name: wavelet      # VisuShrink: db4, 6 levels (details above fs/128 ≈ 4.5 Hz), soft
      wavelet: db4
      level: 6
      mode: soft
      threshold: universal
      sigma: per_level
    - name: wavelet      # SureShrink with hard thresholding, same levels
      label: wavelet-sure-hard
      level: 6
      mode: hard
      threshold: sure
      sigma: per_level
    - name: rls          # memory 1/(1-λ) = 5000 frames ≈ 8.7 s
      order: 8
      lam: 0.9998
    - name: lms          # normalised LMS, constant regressor near the input rms (~2 mg)
      order: 8
      mu: 0.01
      bias_g: 0.002
