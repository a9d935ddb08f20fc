"""The run's beat: which estimator supplies it, and whether it agrees with the prediction.

Beat = |f_update − k·f_frame|, k = round(f_update/f_frame) (Hz). Sources, first that applies:

1. ``"update-rate estimate"``: reads oversample (≥ 2 frames per update) and the change-instant
   estimator measured f_update (``update_rate``; None when it could not) — beat and k from it.
   When the torn-event estimator also resolved an update rate, the two are cross-checked (a
   note when they differ by more than 5 combined standard errors and 1e-6 relative).
2. ``"torn-events"``: :func:`benchctl.analysis.beat.estimate_torn_beat` found an unambiguous
   line. An ambiguous one gives no beat (None) and a note with the candidates.
3. ``"signal"``: the comb spacing of the sample PSD (``comb_spacing``, None without a comb),
   unless it may be a harmonic of the beat (``comb_caveat``: its fundamental is below what the
   record resolves, or ambiguous): then the beat is None and the caveat is the note — never
   a harmonic printed as the beat.

The inputs are plain (value Hz, standard error Hz or None) pairs, so this room needs neither the
rate estimators nor the comb detector.

Agreement: ``beat_agrees`` is False when |measured − predicted| exceeds the larger of
``beat_tolerance`` × predicted beat, ``beat_tolerance_update`` × predicted update rate and
3 standard errors, or when the measured alias order k differs from the predicted one
(round(predicted update rate / measured frame rate)); None when either side is missing.
"""

from __future__ import annotations

import math
from typing import Any

from benchctl.analysis.beat.estimate import BeatEstimate
from benchctl.analysis.settings import AnalysisSettings
from benchctl.bench.timing import alias_order, beat_regime

#: (value Hz, standard error Hz or None)
Measured = tuple[float, float | None]


def select_beat(
    update_rate: Measured | None,
    tb: BeatEstimate,
    comb_spacing: Measured | None,
    frame_rate_hz: float,
    beat_predicted_hz: float | None,
    update_rate_predicted_hz: float | None,
    s: AnalysisSettings,
    torn_count: int,
    comb_caveat: str | None = None,
) -> dict[str, Any]:
    """The beat fields of :class:`benchctl.analysis.pipeline.RunAnalysis` (module docstring)."""
    notes: list[str] = []
    f_r = frame_rate_hz
    beat = err = None
    src = regime = None
    k: int | None = None
    f_u_tb = tb.update_rate_hz if tb.found and not tb.ambiguous else None
    f_u_tb_err = tb.update_rate_stderr_hz if f_u_tb is not None else None
    remark = tb.ambiguous or bool(tb.flags) if tb.found else torn_count >= s.torn_comb_min_events
    if remark:
        notes.append(tb.reason)
    if update_rate is not None:
        f_u, f_u_err = update_rate
        k = alias_order(f_r, f_u)
        regime = beat_regime(f_r, f_u)
        beat, err, src = abs(f_u - k * f_r), f_u_err, "update-rate estimate"
        if f_u_tb is not None:
            se = math.hypot(f_u_err or 0.0, f_u_tb_err or 0.0)
            if abs(f_u_tb - f_u) > max(5.0 * se, 1e-6 * f_u):
                notes.append(f"torn-event update rate {f_u_tb:.7g} Hz disagrees with the "
                             f"change-instant estimate {f_u:.7g} Hz")
    elif tb.found and not tb.ambiguous:
        beat, err, src = tb.beat_hz, tb.beat_stderr_hz, "torn-events"
        k, regime = tb.alias_order, tb.regime
    elif comb_spacing is not None and comb_caveat:
        notes.append(f"beat not measured: {comb_caveat}")
    elif comb_spacing is not None:
        (beat, err), src = comb_spacing, "signal"
    k_pred = alias_order(f_r, update_rate_predicted_hz) if update_rate_predicted_hz else None
    agrees: bool | None = None
    if beat is not None and beat_predicted_hz is not None:
        tol = max(s.beat_tolerance * beat_predicted_hz,
                  s.beat_tolerance_update * (update_rate_predicted_hz or 0.0),
                  3.0 * (err or 0.0))
        agrees = abs(beat - beat_predicted_hz) <= tol and (k is None or k_pred is None
                                                           or k == k_pred)
        if not agrees:
            notes.append(
                f"measured beat {beat:.6g} Hz ({src}, k = {k}) disagrees with the predicted "
                f"{beat_predicted_hz:.6g} Hz (k = {k_pred}; tolerance ±{tol:.3g} Hz)")
    return {
        "beat_hz": beat,
        "beat_stderr_hz": err,
        "beat_source": src,
        "beat_alias_order": k,
        "beat_regime": regime,
        "beat_ambiguous": bool(tb.found and tb.ambiguous and src != "update-rate estimate"),
        "update_rate_beat_hz": f_u_tb,
        "update_rate_beat_stderr_hz": f_u_tb_err,
        "beat_predicted_hz": beat_predicted_hz,
        "beat_predicted_alias_order": k_pred,
        "beat_agrees": agrees,
        "notes": tuple(notes),
    }
