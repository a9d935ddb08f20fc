"""Calibration summary (pure): fitted timing + clock factor -> measured quantities against the
old profile, the profile fields to write, and held-out checks
(:mod:`benchctl.analysis.calibration.timing`).

A quantity is *written* into the new profile only when it was resolved (``flag`` is None);
a ``warning`` marks a value that is written but where the profile model does not describe
the bench to within the tolerance (e.g. a fixed per-frame time the model cannot represent).
Uncertainties are standard (1 σ) errors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchctl.analysis._base import Result
from benchctl.analysis.calibration.clock import ClockComparison, ClockFit
from benchctl.analysis.calibration.timing import (
    LineFit,
    PeriodPoint,
    TimingFit,
    fit_line,
    fit_spi_scale,
    fit_timing,
    hidden_bytes,
)
from benchctl.bench import timing
from benchctl.bench.config import McuProfile, Profile

#: Relative misfit (model vs measured frame period) above which a warning/flag is raised.
DEFAULT_TOLERANCE = 1e-3
#: SPI clock (Hz) at which the SPI cost per read mode is reported (the protocol default).
REPORT_SPI_HZ = 2.25e6


@dataclass(frozen=True)
class Quantity(Result):
    """One measured (or reported) quantity: ``value`` ± ``stderr`` in ``unit`` against the
    old profile's ``old``; ``field`` = the profile field it sets (``mcu.tc_idle_bits``) or
    None for derived/diagnostic values; ``written`` whether it went into the new profile."""

    name: str
    unit: str
    value: float | bool | None
    stderr: float | None
    old: float | bool | None
    field: str | None = None
    written: bool = False
    flag: str | None = None
    warning: str | None = None
    note: str = ""

    @property
    def difference(self) -> float | None:
        """value − old (numbers only; None for booleans or missing values)."""
        if isinstance(self.value, bool) or isinstance(self.old, bool):
            return None
        if self.value is None or self.old is None:
            return None
        return float(self.value) - float(self.old)


@dataclass(frozen=True)
class Calibration(Result):
    """Everything the command prints and writes. ``updates``: profile field -> new value;
    ``points``: measured period, old and new prediction (s) and residual (new, relative)."""

    quantities: list[Quantity]
    updates: dict[str, float | bool]
    points: list[dict[str, object]]
    flags: list[str]
    line_fits: list[LineFit] = field(default_factory=list)
    timing_fit: TimingFit | None = None
    clock_fit: ClockFit | None = None
    #: why the measured profile fails its own check (held-out settings it does not predict,
    #: fitted ones it misfits, beyond the tolerance); empty when it passes
    check_failures: list[str] = field(default_factory=list)
    host_clock: ClockComparison | None = None

    def profile(self, old: Profile) -> Profile:
        """``old`` with every written quantity replaced."""
        mcu = {k.split(".", 1)[1]: v for k, v in self.updates.items() if k.startswith("mcu.")}
        sensor = {k.split(".", 1)[1]: v for k, v in self.updates.items()
                  if k.startswith("sensor.")}
        return old.model_copy(update={"mcu": old.mcu.model_copy(update=mcu),
                                      "sensor": old.sensor.model_copy(update=sensor)})


def _period(mcu: McuProfile, p: PeriodPoint) -> float:
    return timing.frame_period_s(mcu, p.baud, p.spi_hz, p.read_mode, p.pacing)  # type: ignore[arg-type]


def _intercept_s(mcu: McuProfile, pts: Sequence[PeriodPoint]) -> float:
    """Mean time per frame beyond 3 bytes (s) the profile gives at these points."""
    return float(np.mean([_period(mcu, p) - 3 * timing.bits_per_byte(mcu, p.pacing) / p.baud  # type: ignore[arg-type]
                          for p in pts]))


def _round(value: float, stderr: float | None) -> float:
    """``value`` rounded to two significant digits of ``stderr`` (10 digits without one)."""
    if not stderr or not math.isfinite(stderr):
        return float(f"{value:.10g}")
    return round(value, 1 - math.floor(math.log10(stderr)))


def _timing_quantities(
    old: McuProfile, fit: TimingFit, lines: Sequence[LineFit], pts: Sequence[PeriodPoint],
    warn: str | None, tolerance: float,
) -> list[Quantity]:
    out: list[Quantity] = []
    new = fit.mcu(old)
    for lf in lines:
        old_a = 3 * timing.bits_per_byte(old, lf.pacing)  # type: ignore[arg-type]
        lp = [p for p in pts if p.role == "line" and p.pacing == lf.pacing]
        out.append(Quantity(f"{lf.pacing}: bit times per frame", "bit times", lf.bits_per_frame,
                            lf.bits_per_frame_stderr, old_a, note="line fit T = a/B + b"))
        b_warn = None
        misfit = abs(lf.fixed_s - _intercept_s(new, lp))
        if misfit > max(5 * lf.fixed_stderr_s, tolerance * min(p.period_s for p in lp)):
            b_warn = (f"fixed time per frame {lf.fixed_s * 1e6:.3f} µs at fast SPI: the profile "
                      "models it only as unhidden SPI time")
        old_b = _intercept_s(old, lp)
        out.append(Quantity(f"{lf.pacing}: fixed time per frame", "s", lf.fixed_s,
                            lf.fixed_stderr_s, old_b, warning=b_warn, note="line fit b"))
    for pacing in ("tc", "b2b"):
        name = f"mcu.{pacing}_idle_bits"
        old_v = float(getattr(old, f"{pacing}_idle_bits"))
        if pacing not in fit.bits_per_byte:
            out.append(Quantity(name, "bit times", None, None, old_v, name,
                                flag="pacing not measured"))
            continue
        beta, err = fit.bits_per_byte[pacing]
        idle = beta - old.byte_bits
        w = warn or (f"fitted {idle:.4g} clipped to 0" if idle < -3 * err else None)
        out.append(Quantity(name, "bit times", _round(max(0.0, idle), err), err, old_v, name, True,
                            warning=w, note=f"byte_bits {old.byte_bits:g} kept (8N1)"))
    c2 = fit.chi2
    note = f"chi2 overlap {c2['overlap']:.3g}, no overlap {c2['no_overlap']:.3g}, dof {fit.dof}"
    out.append(Quantity("mcu.spi_overlaps_tx", "", fit.overlap, None, old.spi_overlaps_tx,
                        "mcu.spi_overlaps_tx", fit.overlap_resolved,
                        None if fit.overlap_resolved else "neither hypothesis fits decisively "
                        "better (need points with SPI longer than one byte)", warn, note))
    if fit.gap_s is None or fit.gap_stderr_s is None:
        out.append(Quantity("mcu.spi_cs_gap_s", "s", None, None, old.spi_cs_gap_s,
                            "mcu.spi_cs_gap_s", flag="SPI time hidden at every point"))
        return out
    gw = warn or (f"fitted {fit.gap_s:.3g} s clipped to 0"
                  if fit.gap_s < -3 * fit.gap_stderr_s else None)
    out.append(Quantity("mcu.spi_cs_gap_s", "s", _round(max(0.0, fit.gap_s), fit.gap_stderr_s),
                        fit.gap_stderr_s,
                        old.spi_cs_gap_s, "mcu.spi_cs_gap_s", True, warning=gw))
    scale = fit_spi_scale(pts, fit, old)
    if scale is not None:
        eps, eps_err, g2, g2_err = scale
        sw = (f"SPI reads take {eps:.5f} × 8/f per byte: SPI time the profile does not model "
              "(e.g. periodic extra reads)" if abs(eps - 1) > max(5 * eps_err, tolerance) else None)
        out.append(Quantity("SPI time scale (diagnostic)", "", eps, eps_err, 1.0, warning=sw,
                            note=f"with it free: gap {g2 * 1e6:.5f} ± {g2_err * 1e6:.2g} µs"))
    spi = timing.achieved_spi_hz(REPORT_SPI_HZ, old.spi_clock_source_hz)
    for mode in ("pair", "burst"):
        k = len(timing.spi_transactions(mode))  # type: ignore[arg-type]
        out.append(Quantity(f"SPI read, {mode} @ {spi / 1e6:g} MHz", "s",
                            timing.spi_read_time_s(mode, spi, fit.gap_s),  # type: ignore[arg-type]
                            k * fit.gap_stderr_s,
                            timing.spi_read_time_s(mode, spi, old.spi_cs_gap_s),  # type: ignore[arg-type]
                            note=f"8·n/f + {k}·gap"))
    for pacing in sorted({p.pacing for p in pts}):
        beta = fit.bits_per_byte.get(pacing, (timing.bits_per_byte(old, pacing), 0))[0]  # type: ignore[arg-type]
        hb = [h for p in pts if p.pacing == pacing and p.role in ("spi", "check")
              if (h := hidden_bytes(p, beta, fit.gap_s, old.sensor_check_interval_s))
              is not None]
        if not hb:
            continue
        mean, sd = float(np.mean(hb)), float(np.std(hb)) if len(hb) > 1 else 0.0
        model = float(timing.tx_hidden_bytes(pacing, fit.overlap))  # type: ignore[arg-type]
        hw = (f"the SPI read hides {mean:.2f} byte times under {pacing} pacing, the profile "
              f"model {model:g}" if abs(mean - model) > 0.05 else None)
        out.append(Quantity(f"{pacing}: SPI time hidden behind TX", "byte times", mean, sd,
                            model, warning=hw, note=f"{len(hb)} points with SPI exposed"))
    return out


def summarise(
    old: Profile,
    points: Sequence[PeriodPoint],
    clock: ClockFit | None,
    *,
    tick_hz: float | None = None,
    clock_odr_hz: float | None = None,
    problem: str | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    host_clock: ClockComparison | None = None,
) -> Calibration:
    """Fit ``points`` (frame periods) and combine with ``clock`` into quantities and updates.

    ``tick_hz``: the END lines' TICKHZ (written as reported). ``problem``: a reason that makes
    every measurement unresolved (e.g. the MCU reports the HSI clock): nothing is written.
    ``host_clock``: the clock stream's frame rate by the host's clock against the MCU's (a
    flag when they disagree beyond their bound). The profile fails its own check
    (``check_failures``) when a held-out setting's or a fitted one's frame period differs
    from the new profile's prediction by more than ``tolerance`` (relative) plus 3 standard
    errors of the measured period.
    """
    mcu = old.mcu
    qs: list[Quantity] = []
    failures: list[str] = []
    fit: TimingFit | None = None
    lines: list[LineFit] = []
    fitted = [p for p in points if p.role != "check"]
    if problem is None and fitted:
        fit = fit_timing(points, mcu)
        new_mcu = fit.mcu(mcu)
        worst = max(abs(_period(new_mcu, p) / p.period_s - 1) for p in fitted)
        beyond = max(abs(_period(new_mcu, p) / p.period_s - 1) - 3 * p.stderr_s / p.period_s
                     for p in fitted)
        warn = (f"profile model misfits this bench by up to {worst * 1e6:.0f} ppm"
                if beyond > tolerance else None)
        if warn:
            failures.append(f"fitted settings: {warn} (tolerance {tolerance * 1e6:.0f} ppm)")
        for pacing in sorted({p.pacing for p in fitted}):
            lp = [p for p in fitted if p.role == "line" and p.pacing == pacing]
            if len({p.baud for p in lp}) >= 3:
                lines.append(fit_line(lp))
        qs += _timing_quantities(mcu, fit, lines, points, warn, tolerance)
    else:
        why = "not measured (clock check failed)" if problem else "no frame period measured"
        qs += [Quantity(f"mcu.{n}", u, None, None, getattr(mcu, n), f"mcu.{n}", flag=why)
               for n, u in (("tc_idle_bits", "bit times"), ("b2b_idle_bits", "bit times"),
                            ("spi_overlaps_tx", ""), ("spi_cs_gap_s", "s"))]
    if tick_hz is not None and problem is None:
        qs.append(Quantity("mcu.tick_hz", "Hz", float(tick_hz), 0.0, mcu.tick_hz,
                           "mcu.tick_hz", True, note="reported by END TICKHZ"))
    factor = old.sensor.odr_clock_factor
    if clock is not None and clock.resolved and problem is None:
        assert clock.odr_clock_factor is not None
        qs.append(Quantity("sensor.odr_clock_factor", "",
                           _round(clock.odr_clock_factor, clock.odr_clock_factor_stderr),
                           clock.odr_clock_factor_stderr, factor, "sensor.odr_clock_factor", True,
                           note=f"relative to the MCU clock (with its crystal fast by e the "
                           f"factor against true time is (1 + e) x this); "
                           f"{clock.nominal_odr_hz:g} Hz ODR, "
                           f"{clock.frames_per_update:.1f} frames/update, "
                           f"{clock.n_changes} changes"))
    else:
        why = ("not measured (clock check failed)" if problem else
               clock.reason if clock is not None else "not measured")
        odr = f" at {clock_odr_hz:g} Hz" if clock_odr_hz else ""
        qs.append(Quantity("sensor.odr_clock_factor", "", None, None, factor,
                           "sensor.odr_clock_factor", flag=why + odr))
    if host_clock is not None and problem is None:
        qs.append(_host_clock_quantity(host_clock))
    updates = {q.field: q.value for q in qs if q.written and q.field and q.value is not None}
    new = Calibration(qs, updates, [], []).profile(old).mcu  # type: ignore[arg-type]
    rows: list[dict[str, object]] = []
    for p in points:
        t_new, t_old = _period(new, p), _period(mcu, p)
        res = t_new / p.period_s - 1
        rows.append({**p.to_dict(), "predicted_old_s": t_old, "predicted_new_s": t_new,
                     "residual": res})
        if p.role == "check":
            flag = (f"new profile predicts {t_new * 1e6:.3f} µs ({res * 100:+.2f} %)"
                    if abs(res) - 3 * p.stderr_s / p.period_s > tolerance else None)
            if flag:
                failures.append(f"held-out {p.pacing} {p.read_mode} {p.baud:.0f} baud SPI "
                                f"{p.spi_hz / 1e6:g} MHz measured {p.period_s * 1e6:.3f} µs: "
                                f"{flag}, tolerance {tolerance * 100:g} %")
            qs.append(Quantity(f"check: {p.pacing} {p.read_mode} {p.baud:.0f} baud "
                               f"SPI {p.spi_hz / 1e6:g} MHz", "s", p.period_s, p.stderr_s,
                               t_old, warning=flag,
                               note=f"frame period; new profile {t_new * 1e6:.3f} µs"))
    flags = [problem] if problem else []
    flags += [f"{q.name}: {q.flag}" for q in qs if q.flag]
    flags += [f"{q.name}: {q.warning}" for q in qs if q.warning and not q.flag]
    return Calibration(qs, updates, rows, flags, lines, fit, clock,  # type: ignore[arg-type]
                       failures, host_clock)


def _host_clock_quantity(cmp: ClockComparison) -> Quantity:
    """The host clock check as a (diagnostic) quantity: MCU clock against the host's."""
    name = "MCU clock vs host clock (clock stream)"
    if not cmp.checked or cmp.difference is None or cmp.bound is None:
        return Quantity(name, "", None, None, 0.0, note=f"not checked: {cmp.reason}")
    d, b = cmp.difference, cmp.bound
    host = cmp.host
    note = (f"host / MCU frame rate - 1, bound ±{b:.2g} (not 1σ: read latency over "
            f"{host.duration_s:.1f} s, {host.n_chunks} reads)")
    warn = (f"the MCU clock runs {d * 100:+.3f} % (bound ±{b * 100:.3f} %) against the host "
            "clock: rates the MCU measures (TICKS, sensor.odr_clock_factor) are relative to "
            "its crystal, off by that against true time" if cmp.disagree else None)
    return Quantity(name, "", d, None, 0.0, warning=warn, note=note)
