"""Where a read-synchronous comb must sit in the sample PSD, and whether the detected one does.

The working hypothesis of docs/simulator.md: each read cycle (rate f_r, the frame rate)
disturbs the sensor, which samples the disturbance at its own update instants (rate f_u), and
the host reads the held updates at f_r. A disturbance periodic at f_r has lines at h·f_r; the
update instants alias them to h·f_r mod f_u, and reading at f_r folds them into [0, f_r/2].
The lines that reach the sample PSD are the lattice |m·f_u − n·f_r| (Hz), and its comb from
0 Hz has the **expected spacing** (:func:`expected_comb_spacing_hz`):

* f_u ≥ f_r (reads skip updates or just keep up): Δ = |f_u − k·f_r|, k = round(f_u/f_r) —
  the beat;
* f_u < f_r (reads oversample): Δ = |f_r − n·f_u|, n = round(f_r/f_u) — *not* the beat,
  which is f_u itself there (k = 0). Example: ODR 100 Hz (f_u 97.2 Hz) at 19200 baud
  (f_r 576.58 Hz): Δ = |576.58 − 6·97.2| = 6.62 Hz.

Far from synchronism the teeth j·Δ fold about f_r/2 and the folded teeth |j·Δ − n·f_r| can
themselves lie on a finer comb from 0 Hz (ODR 3200 @ 76800 baud: Δ = 805.3 Hz, every third
tooth folds onto multiples of |3Δ − f_r| = 110.9 Hz), which the comb detector may report.
:func:`check_comb` compares the detected spacing with Δ and names such a relation (a folded
tooth, or a harmonic/sub-harmonic p/q·Δ) instead of leaving a confident wrong number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import binom

from benchctl.analysis.beat.estimate import BeatEstimate
from benchctl.analysis.comb.lines import Comb
from benchctl.analysis.rate.update_rate import UpdateRateEstimate
from benchctl.analysis.settings import AnalysisSettings
from benchctl.bench.timing import read_sync_comb_hz

#: largest tooth number j, numerator p and divisor (q, or m of a folded tooth) tried to
#: explain a detected spacing
MAX_FOLD_TOOTH = 256
MAX_RATIO = 4
MAX_DIVISOR = 5
#: largest total chance that an unrelated spacing matches one of the relations tried
RELATION_CHANCE = 0.01
#: a search stopped by the chance budget before this order cannot call a spacing unrelated
MIN_DECIDED_ORDER = 16
#: standard errors (combined: the detected spacing's and the relation's) within which a
#: relation is named
RELATION_SIGMAS = 3.0
#: teeth m·Δ of the lattice a comb's teeth are checked against, and the largest chance that
#: unrelated teeth land on it as often (:func:`_on_lattice`)
LATTICE_TEETH = 64
LATTICE_ALPHA = 1e-3


def expected_comb_spacing_hz(update_rate_hz: float, frame_rate_hz: float) -> tuple[float, int]:
    """(Δ Hz, multiplier c) of a read-synchronous comb (module docstring); c is how much an
    error in the update rate moves Δ (1 when reads skip, n = round(f_r/f_u) when they
    oversample). The formula is :func:`benchctl.bench.timing.read_sync_comb_hz`."""
    return read_sync_comb_hz(frame_rate_hz, update_rate_hz)


@dataclass(frozen=True)
class CombCheck:
    """``expected_hz`` (Δ), ``tolerance_hz`` used, ``agrees`` (detected within it),
    ``relation`` (how the detected spacing follows from Δ when it does not agree, else None)
    ``note`` (one sentence for the report when it does not agree) and ``decidable`` (False
    when the update rate is too uncertain to relate the spacing to Δ); ``conditional_relation``:
    when Δ is too uncertain to compare, the small ratio p/q·Δ of its central value that the
    spacing matches within 3 of its standard errors (named in the note, not a verdict)."""

    expected_hz: float
    tolerance_hz: float
    agrees: bool
    relation: str | None
    note: str | None
    decidable: bool = True
    conditional_relation: str | None = None

    @property
    def read_synchronous(self) -> bool | None:
        """The detected comb is at Δ or follows from it (a folded tooth, a small ratio); None
        when that cannot be decided (:func:`_relation`)."""
        if self.agrees or self.relation is not None:
            return True
        return False if self.decidable else None


def check_comb(spacing_hz: float, spacing_stderr_hz: float | None, update_rate_hz: float,
               update_rate_err_hz: float, frame_rate_hz: float,
               rel_tolerance: float, delta_err_hz: float | None = None,
               source: str | None = None, teeth_hz: np.ndarray | None = None,
               resolution_hz: float | None = None) -> CombCheck:
    """Compare a detected comb spacing (Hz) with the read-synchronous Δ.

    Tolerance = max(``rel_tolerance``·Δ, σ_Δ, 3·``spacing_stderr_hz``), σ_Δ = c·
    ``update_rate_err_hz`` (the uncertainty of the update rate used: measured, a few standard
    errors; predicted, the profile's allowance) unless ``delta_err_hz`` gives it directly (a
    measured beat). A tolerance above Δ/2 cannot tell anything apart: the check is then
    undecided (``read_synchronous`` None). ``source``: what Δ was computed from, for the note
    (default: the update rate and the frame rate). ``teeth_hz``/``resolution_hz``: the comb's
    teeth (Hz) and PSD resolution, for :func:`_on_lattice` when no relation of the spacing
    fits (a comb fitted to a folded lattice that is not one exact comb)."""
    delta, c = expected_comb_spacing_hz(update_rate_hz, frame_rate_hz)
    source = source or (f"from the update rate {update_rate_hz:.7g} Hz and the frame rate "
                        f"{frame_rate_hz:.7g} Hz")
    sigma_delta = c * update_rate_err_hz if delta_err_hz is None else delta_err_hz
    tol = max(rel_tolerance * delta, sigma_delta, 3.0 * (spacing_stderr_hz or 0.0))
    if tol > 0.5 * delta:
        note = (f"sample-PSD comb spacing {spacing_hz:.6g} Hz cannot be compared with the "
                f"read-synchronous spacing {delta:.6g} Hz: that is known only to ±{tol:.3g} Hz "
                f"({source}, the update rate to ±{update_rate_err_hz:.3g} Hz)")
        cond = _ratio_of_central(spacing_hz, spacing_stderr_hz or 0.0, delta)
        if cond:
            note += (f"; it is {cond} of its central value {delta:.6g} Hz within "
                     f"{RELATION_SIGMAS:g} standard errors, which holds only if that value does")
        return CombCheck(delta, tol, False, None, note, False, cond)
    if abs(spacing_hz - delta) <= tol:
        return CombCheck(delta, tol, True, None, None)
    relation, order = _relation(spacing_hz, spacing_stderr_hz or 0.0, delta, frame_rate_hz,
                                update_rate_hz, update_rate_err_hz, delta_err_hz)
    if relation is None and teeth_hz is not None and resolution_hz:
        relation = _on_lattice(np.asarray(teeth_hz, dtype=float), delta, frame_rate_hz,
                               update_rate_hz, update_rate_err_hz, delta_err_hz, resolution_hz)
    decidable = relation is not None or order >= MIN_DECIDED_ORDER
    if relation:
        why = f" = {relation}"
    elif decidable:
        why = (f", not related to it by a fold of order ≤ {order}, 1/m of one (m ≤ "
               f"{MAX_DIVISOR}) or a small ratio within {RELATION_SIGMAS:g} combined standard "
               "errors")
    else:
        why = (f"; with the update rate known to ±{update_rate_err_hz:.3g} Hz a relation to it "
               "cannot be told from a coincidence")
    note = (f"sample-PSD comb spacing {spacing_hz:.6g} Hz is not the read-synchronous spacing "
            f"{delta:.6g} Hz ({source}; tolerance ±{tol:.3g} Hz){why}")
    return CombCheck(delta, tol, False, relation, note, decidable)


def _on_lattice(teeth: np.ndarray, delta: float, f_r: float, f_u: float, err_u: float,
                delta_err: float | None, res: float) -> str | None:
    """The relation text when the comb's teeth (Hz) lie on the read-synchronous lattice
    |m·Δ − n·f_frame|, |m·Δ − n·f_update| (m ≤ :data:`LATTICE_TEETH`, n = round(m·Δ/base)),
    each within half a PSD bin plus its propagated allowance (as in :func:`_relation`): at
    least 3/4 of the teeth, with a binomial chance ≤ :data:`LATTICE_ALPHA` that unrelated
    teeth land that often (per-tooth chance = the lattice's covered share of [0, f_frame/2]).
    Else None."""
    slope = _d_delta_d_update(f_u, f_r)
    pts, allow = [], []
    for m in range(1, LATTICE_TEETH + 1):
        for base, on_u in ((f_r, 0.0), (f_u, 1.0)):
            n = round(m * delta / base)
            fold = m * delta - n * base
            sign = 1.0 if fold >= 0 else -1.0
            if delta_err is None:
                e = abs(sign * (m * slope - n * on_u)) * err_u
            else:
                e = m * delta_err + n * on_u * err_u
            pts.append(abs(fold))
            allow.append(0.5 * res + e)
    p, a = np.asarray(pts), np.asarray(allow)
    if teeth.size < 4:
        return None
    hits = int(np.sum(np.any(np.abs(teeth[:, None] - p[None, :]) <= a[None, :], axis=1)))
    q = min(1.0, float(np.sum(2.0 * a)) / (0.5 * f_r))
    if hits < 0.75 * teeth.size or q >= 1.0:
        return None
    if float(binom.sf(hits - 1, teeth.size, q)) > LATTICE_ALPHA:
        return None
    return (f"its teeth ({hits} of {teeth.size}) lie on the read-synchronous lattice "
            f"|m·Δ − n·f_frame|, |m·Δ − n·f_update| (m ≤ {LATTICE_TEETH}; Δ = {delta:.6g} Hz): "
            "a comb fitted to folded teeth, its spacing no single relation")


def _ratio_of_central(s: float, se_s: float, delta: float) -> str | None:
    """The simplest ratio p/q·Δ (1/1 first, then p ≤ :data:`MAX_RATIO`, q ≤
    :data:`MAX_DIVISOR`, p + q ascending) within :data:`RELATION_SIGMAS` standard errors
    ``se_s`` of ``s`` (Hz), as text; None without one (or without a standard error)."""
    if se_s <= 0 or delta <= 0:
        return None
    if abs(s - delta) <= RELATION_SIGMAS * se_s:
        return "1/1·Δ"
    for order in range(2, MAX_RATIO + MAX_DIVISOR + 1):
        for value, _d, _u, text in _candidates(order, delta, math.inf, math.inf):
            if abs(s - value) <= RELATION_SIGMAS * se_s:
                return text.split(":")[0]
    return None


def _d_delta_d_update(update_rate_hz: float, frame_rate_hz: float) -> float:
    """dΔ/df_update of :func:`expected_comb_spacing_hz` (±1 when reads skip, ∓n when they
    oversample)."""
    f_u, f_r = update_rate_hz, frame_rate_hz
    if f_u >= f_r:
        k = round(f_u / f_r)
        return 1.0 if f_u >= k * f_r else -1.0
    n = math.floor(f_r / f_u + 0.5)
    return -float(n) if f_r >= n * f_u else float(n)


def _candidates(order: int, delta: float, f_r: float, f_u: float,
                ) -> list[tuple[float, float, float, str]]:
    """The relations of complexity ``order`` (module docstring of :func:`_relation`): (value
    Hz, ∂value/∂Δ, ∂value/∂f_update at fixed Δ, text)."""
    out: list[tuple[float, float, float, str]] = []
    for q in range(1, MAX_DIVISOR + 1):
        p = order - q
        if 1 <= p <= MAX_RATIO and p != q and math.gcd(p, q) == 1:
            kind = "a harmonic" if q == 1 else "a sub-harmonic" if p == 1 else "a ratio"
            out.append((p * delta / q, p / q, 0.0,
                        f"{p}/{q}·Δ: {kind} of the read-synchronous spacing"))
    for m in range(1, MAX_DIVISOR + 1):
        j = order - m + 1
        if not 1 <= j <= MAX_FOLD_TOOTH:
            continue
        for base, name, on_u in ((f_r, "f_frame", 0.0), (f_u, "f_update", 1.0)):
            n = round(j * delta / base)
            if n < 1:
                continue
            fold = j * delta - n * base
            sign = 1.0 if fold >= 0 else -1.0
            about = "the frame rate" if name == "f_frame" else "the update rate"
            what = (f"tooth {j} of the comb folded about {about}" if m == 1 else
                    f"a sub-harmonic (1/{m}) of tooth {j} of the comb folded about {about}")
            div = "" if m == 1 else f"/{m}"
            out.append((abs(fold) / m, sign * j / m, -sign * n * on_u / m,
                        f"|{j}·Δ − {n}·{name}|{div}: {what} (its fundamental is Δ = "
                        f"{delta:.6g} Hz)"))
    return out


def _relation(s: float, se_s: float, delta: float, f_r: float, f_u: float, err_u: float,
              delta_err: float | None = None) -> tuple[str | None, int]:
    """(relation, order searched): the simplest relation of the detected spacing ``s`` (Hz,
    standard error ``se_s``) to Δ, tried in order of complexity — a ratio p/q·Δ (p ≤
    :data:`MAX_RATIO`, q ≤ :data:`MAX_DIVISOR`; complexity p + q), a folded tooth
    |j·Δ − n·f_frame| or |j·Δ − n·f_update| (n = round(j·Δ/base) ≥ 1, j ≤
    :data:`MAX_FOLD_TOOTH`) or 1/m of one (m ≤ :data:`MAX_DIVISOR`; complexity j + m − 1).
    A relation is named when |s − value| ≤ a = √((3·se_s)² + e²), e its propagated allowance:
    the update rate's allowance ``err_u`` (≈ 3 standard errors) carried through Δ and the
    base (|∂value/∂f_update|·err_u, the dependence of Δ on f_update included), or, when Δ is
    known directly (``delta_err``, a measured beat), |∂value/∂Δ|·delta_err + the base's
    share of ``err_u``; at equal complexity the closest in allowances wins.

    Look-elsewhere: every relation tried adds the chance 2a/(f_frame/2) that an unrelated
    spacing matches it; the search stops once the total would exceed
    :data:`RELATION_CHANCE` (a poorly known update rate leaves few orders), and the order
    reached is returned with no relation."""
    slope = _d_delta_d_update(f_u, f_r)
    chance = 0.0
    for order in range(2, MAX_FOLD_TOOTH + MAX_DIVISOR):
        best: tuple[float, str] | None = None
        for value, d_delta, d_u, text in _candidates(order, delta, f_r, f_u):
            if delta_err is None:
                e = abs(d_delta * slope + d_u) * err_u
            else:
                e = abs(d_delta) * delta_err + abs(d_u) * err_u
            allow = math.hypot(RELATION_SIGMAS * se_s, e) + 1e-9 * max(f_r, f_u)
            chance += 4.0 * allow / f_r
            if chance > RELATION_CHANCE:
                return (best[1], order) if best else (None, order - 1)
            off = abs(s - value) / allow
            if off <= 1.0 and (best is None or off < best[0]):
                best = (off, text)
        if best is not None:
            return best[1], order
    return None, MAX_FOLD_TOOTH + MAX_DIVISOR - 1


def run_comb_check(comb: Comb, est: UpdateRateEstimate, tb: BeatEstimate, frame_rate_hz: float,
                   update_rate_predicted_hz: float | None,
                   s: AnalysisSettings) -> tuple[float | None, CombCheck | None]:
    """(Δ Hz, check) for a bench run: Δ from the best update rate available — the change-instant
    estimate (± 3 standard errors), else the torn-event one (± 3 s.e.), else, when the
    torn-event beat is measured with its alias order k ≥ 1 but not its sign, Δ = that beat
    (± 3 s.e.; the update rate k·f_r ± beat, sign unknown, only places the folds), else the
    prediction (± ``beat_tolerance_update`` of it); Δ None without any; the check None without
    a detected comb."""
    delta_err: float | None = None
    source: str | None = None
    if est.observable and est.update_rate_hz is not None:
        f_u, err = est.update_rate_hz, 3.0 * (est.update_rate_stderr_hz or 0.0)
    elif tb.found and not tb.ambiguous and tb.update_rate_hz is not None:
        f_u, err = tb.update_rate_hz, 3.0 * (tb.update_rate_stderr_hz or 0.0)
    elif (tb.found and not tb.ambiguous and tb.beat_hz is not None and tb.alias_order
          and tb.alias_order >= 1):
        f_u, err = tb.alias_order * frame_rate_hz + tb.beat_hz, 2.0 * tb.beat_hz
        delta_err = 3.0 * (tb.beat_stderr_hz or 0.0)
        source = (f"the torn-event beat, alias order k = {tb.alias_order}, its sign and so the "
                  "update rate unresolved")
    elif update_rate_predicted_hz:
        f_u, err = update_rate_predicted_hz, s.beat_tolerance_update * update_rate_predicted_hz
    else:
        return None, None
    if not comb.found or comb.spacing_hz is None:
        return expected_comb_spacing_hz(f_u, frame_rate_hz)[0], None
    chk = check_comb(comb.spacing_hz, comb.spacing_stderr_hz, f_u, err, frame_rate_hz,
                     s.beat_tolerance, delta_err, source, comb.teeth_freq_hz, comb.resolution_hz)
    return chk.expected_hz, chk
