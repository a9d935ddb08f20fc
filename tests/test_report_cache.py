"""The report's result cache: a report is never computed twice (benchctl.report.compute.cache).

Each test works on its own copy of a small campaign (two complete runs, one failed) whose
cache a first, cold report filled; the analyses are counted by wrapping the analysis entry
point (``benchctl.report.compute.analyse.analyse_run``), in-process (``jobs=1``).
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cache_support import N, count_analyses, fix_clock, small_campaign
from cli_helpers import run_cli
from test_report_fixtures import make_run_file

from benchctl.report import service
from benchctl.report.compute.cache import codec, key, store
from benchctl.report.model import FitTerm, RunReport, Series, Uncertainty


@pytest.fixture(autouse=True)
def _fixed_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    fix_clock(monkeypatch)


@pytest.fixture
def analyses(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The run ids analysed."""
    return count_analyses(monkeypatch)


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results directory whose cache a cold report filled."""
    d = small_campaign(tmp_path_factory.mktemp("cache") / "results")
    report, _ = service.build_report(d, jobs=1)
    assert report.cache is not None and report.cache["reused"] == 0
    return d


@pytest.fixture
def results(template: Path, tmp_path: Path) -> Path:
    """A private copy of the template (modification times kept, so its cache is valid)."""
    return Path(shutil.copytree(template, tmp_path / "r", symlinks=True))


def _report(d: Path, **kw: Any) -> tuple[bytes, bytes, dict[str, Any] | None]:
    report, _ = service.build_report(d, jobs=1, **kw)
    service.write_outputs(report)
    out = service.default_out(report)  # a variant (--set, --filter, a selection): reports/<id>/
    return ((out / "report.json").read_bytes(), (out / "summary.csv").read_bytes(), report.cache)


def _entries(d: Path) -> list[Path]:
    return sorted((d / store.FOLDER).glob("*.npz"))


def test_second_report_analyses_nothing_and_writes_the_same_files(
        results: Path, analyses: list[str]) -> None:
    cold_json, cold_csv, cache = _report(results, use_cache=False)
    assert cache is None and len(analyses) == 2  # the failed run is never analysed
    analyses.clear()
    warm_json, warm_csv, cache = _report(results)
    assert analyses == []
    assert cache is not None and (cache["reused"], cache["analysed"]) == (2, 1)
    assert warm_json == cold_json and warm_csv == cold_csv
    runs = json.loads(warm_json)["runs"]
    assert runs[0]["file"].startswith(str(results))  # the entry's path is this copy's
    nd = runs[0]["metrics"]["noise_density"]  # numbers keep their uncertainty
    assert nd["uncertainty"] == "interval" and nd["low"] < nd["value"] < nd["high"]


def test_changed_setting_recomputes_then_is_cached_too(results: Path,
                                                       analyses: list[str]) -> None:
    _report(results, sets={"nperseg": 8192})
    assert len(analyses) == 2
    analyses.clear()
    _report(results, sets={"nperseg": 8192})
    assert analyses == []
    _report(results)  # the earlier settings' entries are still there (KEEP per run)
    assert analyses == []
    assert len(_entries(results)) == 4


def test_a_filter_recomputes_only_the_selected_run(results: Path, analyses: list[str]) -> None:
    from benchctl.report.compute.options import make_selection, parse_filters

    _report(results, filters=parse_filters(["lms:order=4"]), selection=make_selection("1", None))
    assert analyses == ["r001"]


def test_modified_run_file_invalidates_its_entry_only(results: Path,
                                                      analyses: list[str]) -> None:
    before = json.loads(_report(results)[0])["runs"]
    assert analyses == []
    f = results / "runs" / "0001_r001.h5"
    f.unlink()
    make_run_file(f, n_frames=N, baud=105000, index=1, run_id="r001", seed=7,
                  torn_fraction=0.01)
    after = json.loads(_report(results)[0])["runs"]
    assert analyses == ["r001"]
    assert after[0]["metrics"] == before[0]["metrics"]
    assert after[1]["metrics"]["noise_density"] != before[1]["metrics"]["noise_density"]


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _garbage(p: Path) -> None:
    p.write_bytes(b"\x00garbage" * 100)


def _pickle(p: Path) -> None:  # an .npy holding a pickled object: must never be loaded
    np.save(p.with_suffix(".tmp.npy"), np.array([{"x": 1}], dtype=object), allow_pickle=True)
    p.with_suffix(".tmp.npy").replace(p)


def _foreign(p: Path) -> None:  # a valid npz of someone else's
    with open(p, "wb") as fh:
        np.savez(fh, meta=np.frombuffer(b'{"format": "other"}', np.uint8))


def _tampered(p: Path) -> None:  # one array value changed, the metadata left as it was
    with np.load(p, allow_pickle=False) as z:
        arrays = {n: z[n].copy() for n in z.files}
    name = next(n for n, a in arrays.items() if n != "meta" and a.dtype.kind == "f" and a.size)
    arrays[name].flat[0] += 1.0
    with open(p, "wb") as fh:
        np.savez(fh, **arrays)


@pytest.mark.parametrize("damage", [_truncate, _garbage, _pickle, _foreign, _tampered])
def test_damaged_entry_is_recomputed_never_trusted(results: Path, analyses: list[str],
                                                   damage: Any) -> None:
    cold_json, cold_csv, _ = _report(results)  # from the cache: equal to a cold report (above)
    assert analyses == []
    entry = next(p for p in _entries(results) if p.name.startswith("0001_r001."))
    damage(entry)
    warm_json, warm_csv, cache = _report(results)
    assert analyses == ["r001"]
    assert cache is not None and cache["reused"] == 1
    assert (warm_json, warm_csv) == (cold_json, cold_csv)
    assert zipfile.is_zipfile(entry)  # rewritten whole
    analyses.clear()
    _report(results)
    assert analyses == []


def test_other_code_recomputes(results: Path, analyses: list[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    other = {**key.code_identity(), "benchctl": "0.0.0-other"}
    monkeypatch.setattr(key, "code_identity", lambda: other)
    _report(results)
    assert sorted(analyses) == ["r000", "r001"]


def test_no_cache_option_neither_reads_nor_writes(results: Path, analyses: list[str],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    shutil.rmtree(results / store.FOLDER)
    code, _, err = run_cli(["report", str(results), "--jobs", "1", "--no-cache"], capsys)
    assert code == 0 and len(analyses) == 2
    assert not (results / store.FOLDER).exists() and "cache" not in err
    code, _, err = run_cli(["report", str(results), "--jobs", "1"], capsys)
    assert code == 0 and len(analyses) == 4
    assert "report: cache: 0 of 3 runs reused" in err
    code, _, err = run_cli(["report", str(results), "--jobs", "2", "--check"], capsys)
    assert code == 1 and len(analyses) == 4  # 1: the failed run fails the check
    assert "report: cache: report current" in err  # its files re-used (test_report_current)
    for p in (results / store.FOLDER).glob("report.*.npz"):
        p.unlink()  # without the stored report: the report again, every run from the cache
    code, _, err = run_cli(["report", str(results), "--jobs", "2", "--check"], capsys)
    assert code == 1 and len(analyses) == 4
    assert "report: cache: 2 of 3 runs reused" in err


def test_unwritable_cache_folder_reports_without_it(results: Path, analyses: list[str]) -> None:
    shutil.rmtree(results / store.FOLDER)
    (results / store.FOLDER).write_text("not a folder")
    _, _, cache = _report(results)
    assert len(analyses) == 2
    assert cache is not None and cache["write_error"] and str(store.FOLDER) in cache["write_error"]


def test_codec_round_trip_keeps_types_and_refuses_the_unknown() -> None:
    r = RunReport(path="p", run_id="x", index=3, status="complete",
                  metrics={"a": np.float64(1.5), "n": np.int64(7), "z": None, "f": float("nan")},
                  uncertainty={"a": Uncertainty("interval", low=1.0, high=2.0, confidence=0.683)},
                  psd=Series(np.arange(4.0), np.ones(4)), adev_fits={"m": np.zeros(2)},
                  fit_terms=[FitTerm("N", None, "µg/√Hz", upper_bound=3.0, supported=False)],
                  filters=[{"label": "lms", "delay": (1, 2.5), 3: "int key"}])
    tree, arrays = codec.encode(r)
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert type(back.metrics["n"]) is np.int64 and back.metrics["n"] == 7
    assert type(back.metrics["a"]) is np.float64 and np.isnan(back.metrics["f"])
    assert back.uncertainty == r.uncertainty and back.fit_terms == r.fit_terms
    assert back.filters == r.filters and isinstance(back.filters[0]["delay"], tuple)
    np.testing.assert_array_equal(back.psd.x, r.psd.x)
    r.filters = [{"obj": object()}]
    with pytest.raises(codec.CodecError):
        codec.encode(r)
    with pytest.raises(codec.CodecError):
        codec.decode({"__d__": "Popen", "f": {}}, {})
