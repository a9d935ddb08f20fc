"""``benchctl calibrate --bench CONFIG [--write NEW.yaml] [--force] [--json]``: measure the
bench profile.

Thin: :func:`benchctl.acquire.calibrate.measure` streams (under the bench lock), the fits are
:mod:`benchctl.analysis.calibration` (timing, clock, summary), and ``--write`` is
:func:`benchctl.acquire.calibrate.write_bench_config`. Prints one table of measured quantities
(value, 1 σ uncertainty, old profile value, difference) and one of the measured frame periods
against the old and the new profile; ``--json`` prints the same as a document on stdout (human
text on stderr). Exit 0; 1 when the measured profile fails its own check (a held-out or fitted
setting it does not predict within ``--tolerance``): nothing is written unless ``--force``,
which writes it with the failure recorded in the file; 2 on bad input; 3 when the bench is
unavailable or reports clocks other than the profile's (nothing is written then); 130 on
SIGINT/SIGTERM/SIGHUP. A labgrid bench's place is acquired for the measurement and released
after it (:func:`benchctl.bench.labgrid.hold.hold_bench`), as ``benchctl run`` does.
"""

from __future__ import annotations

import json
import sys
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from benchctl.acquire.calibrate import (
    CalibrationPlan,
    Measurement,
    Step,
    StepResult,
    measure,
    write_bench_config,
)
from benchctl.acquire.signals import Signals
from benchctl.analysis.calibration.clock import (
    TICK_SIGMA,
    ClockComparison,
    ClockFit,
    compare_clocks,
    fit_clock_factor,
    host_frame_rate,
)
from benchctl.analysis.calibration.summary import DEFAULT_TOLERANCE, Calibration, summarise
from benchctl.analysis.calibration.timing import PeriodPoint, period_point
from benchctl.bench import timing
from benchctl.bench.labgrid.hold import hold_bench
from benchctl.campaign.validation import load_bench
from benchctl.errors import EXIT_BENCH_UNAVAILABLE, EXIT_RUNS_FAILED, ConfigError


def _ints(text: str, what: str) -> tuple[int, ...]:
    try:
        return tuple(int(float(v)) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"{what}: expected comma-separated numbers, got {text!r}") from None


def analyse(meas: Measurement, plan: CalibrationPlan, tolerance: float) -> Calibration:
    """Measurement -> period points + clock fit + host clock check -> :class:`Calibration`."""
    points: list[PeriodPoint] = []
    clock: ClockFit | None = None
    host: ClockComparison | None = None
    mcu = meas.bench.profile.mcu
    for r in meas.results:
        hz = float(r.long.tick_hz)
        if r.step.role == "clock":
            assert r.samples is not None
            clock = fit_clock_factor(r.samples, r.long.frames, r.long.ticks, hz, r.step.odr_hz)
            if r.chunk_times_s is not None and r.chunk_end_offsets is not None:
                rate = host_frame_rate(r.chunk_times_s, r.chunk_end_offsets, timing.FRAME_BYTES)
                host = compare_clocks(rate, r.long.frame_rate_hz, 3 * TICK_SIGMA / r.long.ticks)
            continue
        assert r.short is not None
        points.append(period_point(r.step.role, r.step.pacing, r.step.read_mode,
                                   r.achieved_baud, r.achieved_spi_hz,
                                   (r.short.frames, r.short.ticks),
                                   (r.long.frames, r.long.ticks), hz, mcu))
    return summarise(meas.bench.profile, points, clock, tick_hz=meas.tick_hz,
                     clock_odr_hz=plan.clock_odr_hz, problem=meas.problem, tolerance=tolerance,
                     host_clock=host)


def _fmt(v: object, unit: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    x = float(v)  # type: ignore[arg-type]
    if unit == "s":
        return f"{x * 1e6:.5f} µs"
    return f"{x:.6f}" if unit in ("", "bit times", "byte times") else f"{x:.7g} {unit}"


def _fmt_err(v: float | None, unit: str) -> str:
    if v is None:
        return ""
    return f"{v * 1e6:.2g} µs" if unit == "s" else f"{v:.2g}"


def _table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in rows)


def render(cal: Calibration) -> str:
    """The quantities table, the frame-period table and the flags (text)."""
    rows = [["quantity", "measured", "± 1σ", "old profile", "difference", "note"]]
    for q in cal.quantities:
        note = f"FLAG: {q.flag}" if q.flag else (f"WARN: {q.warning}" if q.warning else q.note)
        if q.written:
            note = "written; " + note
        rows.append([q.name, _fmt(q.value, q.unit), _fmt_err(q.stderr, q.unit),
                     _fmt(q.old, q.unit), _fmt_err(q.difference, q.unit) if q.difference
                     is not None and q.unit == "s" else _fmt(q.difference, q.unit)
                     if q.difference is not None else "", note])
    text = _table(rows)
    if cal.points:
        prow = [["role", "pacing", "read", "baud", "SPI MHz", "measured µs", "± µs", "old µs",
                 "new µs", "new resid. ppm"]]
        for p in cal.points:
            prow.append([str(p["role"]), str(p["pacing"]), str(p["read_mode"]),
                         f"{p['baud']:.0f}", f"{float(p['spi_hz']) / 1e6:g}",  # type: ignore[arg-type]
                         f"{float(p['period_s']) * 1e6:.5f}", f"{float(p['stderr_s']) * 1e6:.1g}",  # type: ignore[arg-type]
                         f"{float(p['predicted_old_s']) * 1e6:.5f}",  # type: ignore[arg-type]
                         f"{float(p['predicted_new_s']) * 1e6:.5f}",  # type: ignore[arg-type]
                         f"{float(p['residual']) * 1e6:+.1f}"])  # type: ignore[arg-type]
        text += "\n\nframe periods (END ΔTICKS/ΔFRAMES):\n" + _table(prow)
    for f in cal.flags:
        text += f"\nflag: {f}"
    for f in cal.check_failures:
        text += f"\nCHECK FAILED: {f}"
    return text


def yaml_comments(cal: Calibration, meas: Measurement) -> tuple[dict[str, str], list[str]]:
    """Per-field comments and header lines of the written profile."""
    day = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    com: dict[str, str] = {}
    for q in cal.quantities:
        if q.field is None:
            continue
        if q.field == "mcu.tick_hz":
            com[q.field] = f"reported by END TICKHZ (was {_fmt(q.old, q.unit)})"
        elif q.written:
            unit = f" {q.unit}" if q.unit not in ("", "s") else ""
            err = "" if not q.stderr else f" ± {_fmt_err(q.stderr, q.unit)}{unit}"
            com[q.field] = f"measured {day}{err} (was {_fmt(q.old, q.unit)})"
            if q.warning:
                com[q.field] += f"; WARN {q.warning}"
        else:
            com[q.field] = f"NOT MEASURED ({q.flag}); kept"
    for q in cal.quantities:  # "tc: bit times per frame" -> mcu.tc_idle_bits
        key = f"mcu.{q.name.split(':')[0]}_idle_bits"
        if q.name.endswith("bit times per frame") and q.value is not None and key in com:
            com[key] += f"; {float(q.value):.5f} ± {q.stderr or 0:.1g} bit times/frame"
    conf = " ".join(f"{k}={meas.conf[k]}" for k in ("BAUD", "SPI") if k in meas.conf)
    com["mcu.usart_clock_hz"] = f"assumed (CONF? after *RST: {conf}: HSE/PLL)"
    com["mcu.spi_clock_source_hz"] = "assumed (see usart_clock_hz)"
    com["mcu.byte_bits"] = "8N1, kept: timing cannot separate it from the idle bits"
    ident = meas.identity
    fw = f"{ident.firmware} {ident.version} ({ident.board})" if ident else "?"
    header = [f"measured by `benchctl calibrate` {day} on {meas.bench.resolved_url()} ({fw});",
              "frame periods from END ΔTICKS/ΔFRAMES, clock factor from the update instants;",
              "uncertainties are 1 σ standard errors."]
    header += [f"flag: {f}" for f in cal.flags]
    if cal.check_failures:
        header += ["CHECK FAILED, written anyway with --force: this profile does not predict "
                   "what was measured:"]
        header += [f"  {f}" for f in cal.check_failures]
    return com, header


def document(cal: Calibration, meas: Measurement, expected_s: float,
             written: Path | None) -> dict[str, Any]:
    """The ``--json`` document."""
    ident = meas.identity
    return {
        "bench": meas.bench.name, "source": meas.bench.source,
        "url": meas.bench.resolved_url(),
        "identity": None if ident is None else ident.__dict__,
        "conf": meas.conf, "problem": meas.problem,
        "expected_s": expected_s, "wall_s": meas.wall_s,
        "quantities": [{**q.to_dict(), "difference": q.difference} for q in cal.quantities],
        "points": cal.points, "flags": cal.flags, "check_failures": cal.check_failures,
        "host_clock": None if cal.host_clock is None else cal.host_clock.to_dict(),
        "line_fits": [lf.to_dict() for lf in cal.line_fits],
        "timing_fit": None if cal.timing_fit is None else cal.timing_fit.to_dict(),
        "clock_fit": None if cal.clock_fit is None else cal.clock_fit.to_dict(),
        "written": None if written is None else str(written),
    }


def register(app: typer.Typer) -> None:
    """Register ``calibrate``."""

    @app.command("calibrate")
    def calibrate_cmd(
        bench: Annotated[Path, typer.Option("--bench", help="bench config (configs/*.yaml)")],
        write: Annotated[Path | None, typer.Option(
            "--write", help="write the bench config with the measured profile here")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="print a JSON document")] = False,
        frames: Annotated[int, typer.Option(
            help="frames of each timing stream (one of 1/4 runs first)")] = 20000,
        spi_frames: Annotated[int, typer.Option(help="frames per slow-SPI stream")] = 5000,
        bauds: Annotated[str, typer.Option(help="line-fit bauds, bit/s")] =
            "115200,230400,460800,921600",
        spi_baud: Annotated[int, typer.Option(
            help="baud of the slow-SPI points (and half of it)")] = 921600,
        slow_spi: Annotated[str, typer.Option(help="slow SPI clocks, Hz")] = "1125000,562500",
        pacings: Annotated[str, typer.Option(help="pacing modes to fit")] = "tc,b2b",
        clock_odr: Annotated[float, typer.Option(help="ODR of the clock stream, Hz")] = 25.0,
        clock_baud: Annotated[int, typer.Option(help="baud of the clock stream")] = 115200,
        clock_updates: Annotated[int, typer.Option(help="sensor updates to observe")] = 300,
        axis: Annotated[str, typer.Option(help="axis streamed (x, y, z)")] = "z",
        tolerance: Annotated[float, typer.Option(
            help="relative model misfit that is flagged")] = DEFAULT_TOLERANCE,
        plan_only: Annotated[bool, typer.Option(
            "--plan", help="print the settings and the expected duration only")] = False,
        force: Annotated[bool, typer.Option(
            "--force", help="--write even when the measured profile fails its own check "
            "(the failure is recorded in the file)")] = False,
    ) -> None:
        """Measure bit times per frame, SPI cost and sensor clock factor through the protocol."""
        config = load_bench(bench)
        pace = tuple(p.strip().lower() for p in pacings.split(",") if p.strip())
        if not pace or not set(pace) <= {"tc", "b2b"} or axis not in ("x", "y", "z"):
            raise ConfigError(f"--pacings {pacings!r} / --axis {axis!r}: allowed tc,b2b / x,y,z")
        plan = CalibrationPlan(bauds=_ints(bauds, "--bauds"), pacings=pace, frames=frames,
                               spi_frames=spi_frames, spi_baud=spi_baud,
                               slow_spi_hz=tuple(map(float, _ints(slow_spi, "--slow-spi"))),
                               clock_odr_hz=clock_odr,
                               clock_baud=clock_baud, clock_updates=clock_updates, axis=axis)
        steps = plan.validate(config.profile)
        expected = plan.expected_duration_s(config.profile)
        err = sys.stderr
        n_streams = sum(2 if s.frames_short else 1 for s in steps)
        print(f"calibrate {config.name}: {len(steps)} settings, {n_streams} streams, expected "
              f"≈ {expected:.0f} s of wall time on hardware (a virtual-time bench is faster)",
              file=err, flush=True)
        clock = next(s for s in steps if s.role == "clock")
        per_update = clock.frames_long / plan.clock_updates
        if per_update < 100:
            print(f"warning: the profile predicts {per_update:.1f} frames per update at "
                  f"{clock_odr:g} Hz / {clock_baud} baud (< 100): the clock factor will not "
                  "resolve", file=err)
        if plan_only:
            for s in steps:
                print(f"  {s.label()}  frames {s.frames_short}+{s.frames_long}", file=err)
            return

        def progress(i: int, n: int, step: Step, res: StepResult) -> None:
            rate = res.long.frames * res.long.tick_hz / res.long.ticks
            print(f"[{i}/{n}] {step.label()}: {rate:.2f} frames/s", file=err, flush=True)

        stop = threading.Event()
        with Signals(stop, raise_in_main=True), hold_bench(  # a labgrid place, as run does
                config, lock=False, stop=stop, on_note=lambda m: print(f"note: {m}", file=err)):
            meas = measure(config, plan, progress=progress, note=lambda m: print(m, file=err))
        cal = analyse(meas, plan, tolerance)
        written: Path | None = None
        failed = bool(cal.check_failures)
        if write is not None and meas.problem is None and (force or not failed):
            com, header = yaml_comments(cal, meas)
            write_bench_config(config, write, cal.profile(config.profile), com, header)
            written = write
        if as_json:
            doc = document(cal, meas, expected, written)
            sys.stdout.write(json.dumps(doc, indent=2, default=str) + "\n")
        else:
            print(render(cal))
            print(f"measured in {meas.wall_s:.1f} s" + (f"; wrote {written}" if written else ""))
        if meas.problem is not None:
            print(f"benchctl: {meas.problem}; nothing written", file=err)
            sys.exit(EXIT_BENCH_UNAVAILABLE)
        if failed:
            what = (f"; wrote {written} anyway (--force), the failure recorded in it"
                    if written else "; nothing written (--force writes it anyway)"
                    if write is not None else "")
            print(f"benchctl: the measured profile fails its own check: "
                  f"{cal.check_failures[0]}{what}", file=err)
            sys.exit(EXIT_RUNS_FAILED)
