"""The referral of one bench run: its fit, band density and rates → referred-to-sensor estimates.

:func:`refer_run` is what :func:`benchctl.analysis.pipeline.analyze_run` calls for a bench run
(read mode known): it takes the record's IEEE 952 fit (its supported terms, its τ points, its
floor), the band noise density with its interval, the headline update rate ± its standard
error, the frame rate, the read mode and the torn fraction, and returns
:class:`RunReferral` — :func:`benchctl.analysis.mismatch.refer.refer_to_sensor`'s result plus
whether each referred value is *valid*.

Rules (docs/analysis/mismatch.md, *In the run analysis*):

* the update rate is the run's headline (measured: change instants or torn events); when the
  run cannot measure it (burst reads slower than the updates, no torn events) the bench
  profile's prediction is used with a relative standard error :data:`PROFILE_RATE_REL_SE`
  (and a note); with neither, nothing is referred (note: unresolved);
* **spectral lines** (a comb found, or τ points the fit had to exclude / an inadequate fit):
  lines add power the law does not describe. On the simulator's read-synchronous pulse this
  biased the referred N by up to +10 % in the hold regime (docs/analysis/mismatch.md), so the
  referred values are *withheld* (``valid`` False, value None in the report, a note); the
  factor of the law is still given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.allan.deviation import AllanResult
from benchctl.analysis.fit.model import Ieee952Fit, select_tau
from benchctl.analysis.mismatch.law import ReadMode
from benchctl.analysis.mismatch.refer import DENSITY, Estimate, ReferredEstimates, refer_to_sensor

#: relative standard error given to the bench profile's update rate when the run cannot
#: measure its own (the profile's calibrated clock factor, taken as known to 2 %)
PROFILE_RATE_REL_SE = 0.02
#: the note of withheld values (a prefix of it identifies the case)
LINES_WITHHELD = ("referral withheld: spectral lines or a comb in the record (or τ points the "
                  "noise fit had to exclude) add power the mismatch law does not describe, so "
                  "the referred-to-sensor values would be biased (up to +10 % in N on the "
                  "simulator's read-synchronous pulse); the factor of the law is still given")


@dataclass(frozen=True)
class RunReferral(Result):
    """``referred``: the referral (values in g units, density in µg/√Hz, factors, law, notes);
    ``valid``: False when the referred values must not be shown (``withheld_reason`` says
    why, it is also the first of ``notes``); ``update_rate_source`` ``"measured"`` or
    ``"profile"`` (None: unresolved); ``notes`` the referral's notes, one sentence each."""

    referred: ReferredEstimates
    valid: bool
    withheld_reason: str | None
    update_rate_source: str | None
    notes: tuple[str, ...]


def fit_tau_points(fit: Ieee952Fit, allan: AllanResult) -> np.ndarray:
    """The τ points (s) the fit used: its range, finite AVAR, without its excluded points."""
    sel = select_tau(allan, fit.tau_min_s, fit.tau_max_s)
    sel &= ~np.isin(allan.tau_s, fit.excluded_tau_s)
    return allan.tau_s[sel]


class _Record(Protocol):
    """What :func:`refer_run` reads of a record (a ``pipeline.RecordingAnalysis``)."""

    fit: Ieee952Fit | None
    allan: AllanResult
    n_samples: int
    noise_density_ug_rthz: float
    noise_density_ci_ug_rthz: tuple[float, float] | None
    density_band_hz: tuple[float, float]
    psd: Any
    comb: Any


def refer_run(
    rec: _Record,
    *,
    frame_rate_hz: float,
    update_rate_hz: float | None,
    update_rate_stderr_hz: float | None,
    update_rate_predicted_hz: float | None,
    read_mode: ReadMode,
    n_torn: int,
    torn_repaired: bool,
    latch_offset_s: float,
) -> RunReferral | None:
    """Refer one run's record ``rec`` (module docstring; its fit, Allan τ points, band density
    in µg/√Hz with its 68.3 % interval, Welch length, comb); None without a fit. Rates in Hz,
    ``n_torn`` torn reads among its frames, ``latch_offset_s`` the pair mode's DATAx1 delay
    (s)."""
    fit, allan = rec.fit, rec.allan
    if fit is None:
        return None
    as_sampled = {name: Estimate(t.value, t.low, t.high) for name, t in fit.terms.items()
                  if t.supported and t.value is not None}
    ci = rec.noise_density_ci_ug_rthz
    lo, hi = ci if ci is not None else (None, None)
    as_sampled[DENSITY] = Estimate(rec.noise_density_ug_rthz, lo, hi)
    measured = update_rate_hz is not None and update_rate_hz > 0
    if measured:
        f_u, f_se, source = update_rate_hz, update_rate_stderr_hz, "measured"
    elif update_rate_predicted_hz:
        f_u = update_rate_predicted_hz
        f_se, source = PROFILE_RATE_REL_SE * update_rate_predicted_hz, "profile"
    else:
        f_u, f_se, source = None, None, None
    lines = bool(rec.comb.found) or not fit.model_adequate or fit.excluded_tau_s.size > 0
    ref = refer_to_sensor(
        as_sampled, frame_rate_hz=frame_rate_hz, update_rate_hz=f_u,
        update_rate_stderr_hz=f_se, n_frames=rec.n_samples, tau_s=fit_tau_points(fit, allan),
        read_mode=read_mode, torn_fraction=min(n_torn / max(rec.n_samples, 1), 0.49),
        latch_offset_s=latch_offset_s, torn_repaired=torn_repaired or n_torn == 0,
        band_hz=rec.density_band_hz, nperseg=int(rec.psd.nperseg), floor=fit.systematic_floor,
        update_rate_measured=measured, lines_present=lines)
    notes = list(ref.notes)
    if source == "profile":
        notes = [n.replace("(not measured in this run)", "(not measured in this run, taken as "
                           f"known to {100 * PROFILE_RATE_REL_SE:.0f} %)") for n in notes]
    withheld = LINES_WITHHELD if lines and f_u is not None else None
    if withheld:
        notes = [withheld, *(n for n in notes if not n.startswith("spectral lines"))]
    return RunReferral(ref, withheld is None, withheld, source, tuple(notes))
