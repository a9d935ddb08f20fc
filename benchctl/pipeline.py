"""Batch analysis of run files: raw bytes -> decoded samples -> analysis -> RunReport.

The report never trusts the stored samples: every run's raw stream bytes are decoded again
with :func:`benchctl.protocol.decode_frames` semantics (incrementally, block by block, so memory
stays at one int16 array plus one block), compared with the stored samples (the result is
stated in ``RunReport.raw_check``) and the *decoded* samples are analysed.

Runs are analysed in parallel by a :class:`concurrent.futures.ProcessPoolExecutor`
(``jobs`` workers, default ``os.cpu_count()``); each worker returns a small, picklable
:class:`benchctl.report.model.RunReport` (plot arrays already reduced). With ``jobs == 1`` or a
single run, the work runs in this process (no pickling, no extra copy of the interpreter).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import re
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml

from benchctl import outdir
from benchctl.errors import ConfigError
from benchctl.protocol import FrameDecoder
from benchctl.report.model import RunReport
from benchctl.store import read_run

#: Raw bytes decoded per block (a multiple of the HDF5 chunk keeps reads aligned).
DECODE_BLOCK_BYTES = 3 * (1 << 22)
_ATTEMPT_RE = re.compile(r"^(\d{4}_.+?)\.attempt(\d+)\.(failed|aborted)\.h5$")


# --------------------------------------------------------------------------- discovery


def resolve_results_dir(path: Path | None, default_root: Path = Path("results")) -> Path:
    """The results directory to report on.

    ``path`` may be a run directory (``<output>/<campaign>/<stamp>``), a campaign folder (its
    ``latest``), or an output root holding one campaign. ``None``: the latest campaign under
    ``./results``. Raises ConfigError (exit 2) when nothing is there.
    """
    root = default_root if path is None else Path(path)
    if not root.exists():
        raise ConfigError(f"{root}: results directory not found")
    if not root.is_dir():
        raise ConfigError(f"{root}: not a directory (expected a results directory)")
    found = outdir.find_latest(root)
    if found is not None and _has_runs(found):
        return found
    if _has_runs(root):
        return root
    # an output root: pick the newest campaign run directory below it
    candidates = [d for c in sorted(root.iterdir()) if c.is_dir()
                  for d in [outdir.find_latest(c)] if d is not None and _has_runs(d)]
    if candidates:
        return max(candidates, key=lambda d: (d.stat().st_mtime, d.name))
    raise ConfigError(f"{root}: no run files (*.h5) found (expected <dir>/runs/*.h5)")


def _has_runs(d: Path) -> bool:
    runs = d / outdir.RUNS
    return (runs.is_dir() and any(runs.glob("*.h5"))) or any(d.glob("*.h5"))


def discover_run_files(results_dir: Path) -> list[Path]:
    """Run files of a results directory, in run order.

    Complete runs (``<index>_<run_id>.h5``) plus, for runs that never completed, their latest
    failed/aborted attempt file (so the report can list the error). Attempts of runs that
    completed on a retry are left out.
    """
    runs = results_dir / outdir.RUNS
    folder = runs if runs.is_dir() else results_dir
    complete: dict[str, Path] = {}
    attempts: dict[str, tuple[int, Path]] = {}
    for p in sorted(folder.glob("*.h5")):
        m = _ATTEMPT_RE.match(p.name)
        if m:
            key, k = m.group(1), int(m.group(2))
            if key not in attempts or attempts[key][0] < k:
                attempts[key] = (k, p)
        else:
            complete[p.stem] = p
    chosen = dict(complete)
    for key, (_, p) in attempts.items():
        chosen.setdefault(key, p)
    return [chosen[k] for k in sorted(chosen)]


# --------------------------------------------------------------------------- per-run work


@dataclass
class DecodedRun:
    """Samples decoded from a run's raw bytes and how they compare with the stored ones."""

    samples: np.ndarray  # int16, LSB, decoded from raw
    frames: int
    sync_losses: int
    discarded_bytes: int
    matches_stored: bool
    check: str


def decode_and_verify(path: Path, n_stored: int) -> DecodedRun:
    """Decode ``raw/bytes`` block by block and compare with ``samples`` as it goes.

    Memory: one int16 array of the decoded samples plus one block of raw bytes and stored
    samples. The comparison is exact (every sample).
    """
    decoder = FrameDecoder()
    parts: list[np.ndarray] = []
    n_out = 0
    first_diff: int | None = None
    with h5py.File(path, "r") as f:
        raw = f["raw/bytes"]
        stored = f["samples"]
        for start in range(0, raw.shape[0], DECODE_BLOCK_BYTES):
            block = decoder.feed(raw[start : start + DECODE_BLOCK_BYTES])
            if block.size:
                if first_diff is None and n_out < n_stored:
                    ref = stored[n_out : min(n_out + block.size, n_stored)]
                    neq = np.flatnonzero(block[: ref.size] != ref)
                    if neq.size:
                        first_diff = n_out + int(neq[0])
                parts.append(block)
                n_out += block.size
    stats = decoder.finish()
    samples = np.concatenate(parts) if parts else np.zeros(0, np.int16)
    del parts
    if first_diff is None and n_out == n_stored:
        check = f"raw bytes re-decoded: {n_out} samples, identical to the stored samples"
        ok = True
    elif first_diff is not None:
        check = (f"raw bytes re-decoded: differ from the stored samples at sample {first_diff}"
                 f" (analysis uses the re-decoded samples)")
        ok = False
    else:
        check = (f"raw bytes re-decoded: {n_out} samples, stored file has {n_stored}"
                 f" (analysis uses the re-decoded samples)")
        ok = False
    return DecodedRun(samples, stats.frames, stats.sync_losses, stats.discarded_bytes, ok, check)


def campaign_analysis_section(campaign_yaml: str) -> dict[str, Any]:
    """The ``analysis:`` mapping of a campaign's YAML text ({} when absent)."""
    try:
        data = yaml.safe_load(campaign_yaml) if campaign_yaml else None
    except yaml.YAMLError:
        return {}
    section = data.get("analysis") if isinstance(data, dict) else None
    return dict(section) if isinstance(section, dict) else {}


def analyse_file(path: str, settings_override: dict[str, Any] | None = None,
                 render: bool = True) -> RunReport:
    """Worker entry point: one run file -> RunReport (never raises for a bad run).

    ``render``: also draw the run's plots (SVG) so the HTML page only assembles them.
    """
    from benchctl.report.analyse import analyse_run

    p = Path(path)
    try:
        run = read_run(p)
    except ConfigError as exc:
        return RunReport(path=path, run_id=p.stem, index=_index_of(p), status="unreadable",
                         error=str(exc))
    base = RunReport(path=path, run_id=run.spec.run_id, index=run.spec.index, status=run.status,
                     error=run.error, settings=run.spec.settings(),
                     bench=run.bench.model_dump(mode="json"), campaign_name=run.spec.campaign,
                     campaign_text=run.campaign_yaml,
                     versions={k[len("version_"):]: str(v) for k, v in run.attrs.items()
                               if k.startswith("version_")})
    if run.status != "complete":
        return base
    decoded = decode_and_verify(p, run.n_samples)
    settings = (campaign_analysis_section(run.campaign_yaml) if settings_override is None
                else settings_override)
    report = analyse_run(base, run, decoded, settings)
    del decoded
    if render and report.ok:
        from benchctl.report.plots import run_svgs

        report.svgs = run_svgs(report)  # rendered here: in parallel, in the worker
    return report


def _index_of(p: Path) -> int:
    m = re.match(r"^(\d+)_", p.name)
    return int(m.group(1)) if m else -1


# --------------------------------------------------------------------------- batch


def default_jobs() -> int:
    """Worker processes by default: the number of CPUs."""
    return os.cpu_count() or 1


def analyse_files(paths: Sequence[Path], jobs: int | None = None,
                  settings_override: dict[str, Any] | None = None) -> list[RunReport]:
    """Analyse every run file, ``jobs`` at a time; results in the order of ``paths``."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs: {jobs} is not allowed (allowed: 1 or more)")
    args = [str(p) for p in paths]
    if jobs == 1 or len(args) <= 1:
        return [analyse_file(a, settings_override) for a in args]
    # Import the analysis stack here, once: forked workers inherit it instead of each paying
    # the scipy/matplotlib import time.
    import benchctl.report.analyse
    import benchctl.report.plots  # noqa: F401

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    with ProcessPoolExecutor(max_workers=min(jobs, len(args)), mp_context=ctx) as pool:
        return list(pool.map(analyse_file, args, [settings_override] * len(args)))
