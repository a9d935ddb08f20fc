"""`benchctl validate` / `schema`: located one-line errors, exit codes, never a traceback."""

from __future__ import annotations

import copy
import json
import os
import random
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchctl.commands.validate import campaign_schema, validate_files

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted((REPO / "campaigns").glob("*.yaml"))

VALID = """\
name: demo
description: a test campaign
sweep:
  odr_hz: [25, 100]
  usart_baud: {start: 102000, stop: 106000, step: 400}
  spi_hz: 2250000
  axis: y
  read_mode: [pair, burst]
capture:
  duration_s: 2
  settle_s: 0.1
repeats: 2
order: random
seed: 7
exclude:
  - {odr_hz: 100, read_mode: burst}
limits:
  - {metric: noise_density, axis: y, max: 400}
analysis:
  nperseg: 4096
"""




def write(tmp_path: Path, text: str | bytes, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def test_valid_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write(tmp_path, VALID)
    code, out, err = run_cli(["validate", str(p)], capsys)
    # 2 odr x 11 baud x 2 read modes - 11 excluded = 33 settings, x 2 repeats
    assert (code, out, err) == (0, f"ok: {p} (66 runs)\n", "")


def test_shipped_campaigns_validate(capsys: pytest.CaptureFixture[str]) -> None:
    assert SHIPPED, "no campaigns shipped"
    code, out, err = run_cli(["validate", *map(str, SHIPPED)], capsys)
    assert code == 0, err
    assert err == ""
    assert out.splitlines() == [
        f"ok: {p} ({n} run{'s' * (n != 1)})"
        for p, n in zip(SHIPPED, [11, 1, 6, 20, 3, 3], strict=True)
        # baud_sweep, filters, mechanism, mismatch, odr_sweep, smoke
    ]


def test_example_hardware_config_loads() -> None:
    from benchctl.campaign.validation import load_bench

    bench = load_bench(REPO / "configs" / "example_hardware.yaml")
    assert bench.port.url == "/dev/ttyUSB0"
    assert bench.profile.sensor.odr_clock_factor == pytest.approx(0.972)
    assert bench.profile.mcu.tc_idle_bits == pytest.approx(1.1)


def lines_of(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln]


@pytest.mark.parametrize(
    "mutate, expected",
    [
        # unknown key at the top level: points at the key
        (lambda t: t + "colour: red\n", r":21:1: colour: unknown key \(allowed: name, "),
        # unknown key nested
        (lambda t: t.replace("  axis: y\n", "  axis: y\n  axes: x\n"),
         r":8:3: sweep\.axes: unknown key"),
        # invalid ODR in a list: points at the element
        (lambda t: t.replace("[25, 100]", "[25, 3000]"),
         r":4:16: sweep\.odr_hz\[1\]: 3000 is not an ADXL346 output data rate \(allowed: 0\.10, "),
        # broken YAML: the parser's own line/col
        (lambda t: t.replace("read_mode: [pair, burst]", "read_mode: [pair, burst"),
         r":9:8: YAML syntax error: (did not find )?expected ',' or '\]'"),
        (lambda t: t.replace("capture:\n  duration_s: 2\n", "capture:\n  frames: 10\n"
                             "  duration_s: 2\n"),
         r":10:3: capture: give exactly one of duration_s"),
        (lambda t: t.replace("name: demo\n", ""), r":1:1: name: required field missing"),
        # a misspelt key: the unknown key is reported, not the "missing" correct one
        (lambda t: t.replace("capture:", "captur:"), r":9:1: captur: unknown key \(allowed: "),
        (lambda t: t.replace("axis: y", "axis: w"),
         r":7:9: sweep\.axis\[0\]: 'w' is not allowed \(allowed: 'x', 'y' or 'z'\)"),
        (lambda t: t.replace("repeats: 2", "repeats: 0"), r":12:10: repeats: 0: input should"),
        (lambda t: t.replace("settle_s: 0.1", "settle_s: .nan"),
         r":11:13: capture\.settle_s: \.nan: input should be a finite number"),
        (lambda t: t.replace("step: 400", "step: 0"),
         r":5:15: sweep\.usart_baud: step must not be 0"),
        (lambda t: t.replace("spi_hz: 2250000", "spi_hz: 1000"),
         r":6:11: sweep\.spi_hz\[0\]: SPI clock 1000 Hz below the slowest setting"),
        (lambda t: t.replace("max: 400", "metric: x"),
         r":18:38: 'metric': duplicate key \(first defined at line 18\)"),
        (lambda t: t.replace("{metric: noise_density, axis: y, max: 400}", "{metric: m}"),
         r":18:5: limits\[0\]: a limit needs max, min or both"),
        (lambda t: t + "zip: [[odr_hz, usart_baud]]\n",
         r":21:7: zip\[0\]: zipped axes must have equal lengths: odr_hz has 2 values, "
         r"usart_baud has 11 values"),
        (lambda t: t.replace("  - {odr_hz: 100, read_mode: burst}", "  - {odr_hz: [25, 100]}"),
         r":15:1: exclude: every run is excluded"),
        (lambda t: t + "bench: 5\n", r":21:8: bench: 5: expected a path to a bench config"),
        (lambda t: t + "bench: nope.yaml\n", r":21:8: bench: 'nope.yaml': file not found"),
        (lambda t: t + "bench:\n  port: {url: sim://, speed: 1}\n",
         r":22:23: bench\.port\.speed: unknown key"),
        (lambda t: t.replace("[25, 100]", "[25, 25]"),
         r":4:16: sweep\.odr_hz\[1\]: duplicate value 25 \(same as \[0\]\)"),
    ],
)
def test_error_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mutate: Any, expected: str
) -> None:
    p = write(tmp_path, mutate(VALID))
    code, out, err = run_cli(["validate", str(p)], capsys)
    assert code == 2
    assert out == ""
    # the expected problem comes first; every further line is another located problem
    assert re.match(re.escape(str(p)) + expected, err), err
    assert all(re.match(re.escape(str(p)) + r":\d+:\d+: \S", ln) for ln in lines_of(err)), err


def test_referenced_bench_error_names_bench_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write(tmp_path, "name: b\nport:\n  url: sim://\n  baudrate: -5\n", "bench.yaml")
    p = write(tmp_path, VALID + "bench: bench.yaml\n")
    code, _, err = run_cli(["validate", str(p)], capsys)
    assert code == 2
    assert err.startswith(f"{tmp_path / 'bench.yaml'}:4:13: port.baudrate: -5: input should be")


@pytest.mark.parametrize(
    "content, expected",
    [
        (b"", r":1:1: file is empty"),
        (b"- a\n- b\n", r":1:1: top level is a list"),
        (b"just text\n", r":1:1: top level is a single value"),
        (b"name: x\n\xff\xfe\x00\n", r":2:1: not UTF-8 text"),
        (b"name: x\ndescription: \x00\x01\n", r":2:14: YAML syntax error: unacceptable character"),
        # PyYAML < 6.0.4 recurses (reported at 1:1); 6.0.4+ stops at its own depth limit.
        (b"a: " + b"[" * 3000 + b"]" * 3000 + b"\n", r":1:\d+: YAML nesting too deep$"),
        (b"name: !!python/object/apply:os.system [ls]\n", r":1:7: YAML error: could not"),
        (b"name: x\nseed: " + b"9" * 5000 + b"\n", r":2:7: YAML error: cannot read this value"),
        (b"name: demo\nsweep: {odr_hz: 25, usart_baud: 1e400, axis: y}\ncapture: {frames: 1}\n",
         r":2:33: sweep\.usart_baud\[0\]: \.inf: input should be a valid integer"),
        (b"name: demo\nsweep: {odr_hz: 25, usart_baud: 99999999999999999999999, axis: y}\n"
         b"capture: {frames: 1}\n",
         r":2:33: sweep\.usart_baud\[0\]: 99999999999999999999999: input should be less"),
        (b"? [a]\n: b\n", r":1:3: mapping keys must be plain names"),
        (b"1: b\n", r":1:1: \(top level\): key 1 is not text"),
    ],
)
def test_odd_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, expected: str
) -> None:
    p = write(tmp_path, content)
    code, out, err = run_cli(["validate", str(p)], capsys)
    assert code == 2 and out == ""
    assert re.match(re.escape(str(p)) + expected, err), err
    assert all(re.match(re.escape(str(p)) + r":\d+:\d+: \S", ln) for ln in lines_of(err)), err


def test_missing_directory_unreadable(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = run_cli(["validate", str(tmp_path / "nope.yaml")], capsys)
    assert code == 2 and err == f"{tmp_path / 'nope.yaml'}: file not found\n"
    code, _, err = run_cli(["validate", str(tmp_path)], capsys)
    assert code == 2 and err == f"{tmp_path}: is a directory (expected a YAML file)\n"
    p = write(tmp_path, VALID)
    # An unreadable file, also when running as root (CI), where chmod 0 is not enforced.
    import benchctl.campaign.yaml_io as yaml_io

    real_open = os.open

    def denied(path: object, *args: object, **kwargs: object) -> int:
        if Path(str(path)) == p:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(yaml_io.os, "open", denied)
    code, _, err = run_cli(["validate", str(p)], capsys)
    assert code == 2 and err == f"{p}: cannot read: Permission denied\n"


def test_one_line_per_file_mixed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = write(tmp_path, VALID, "good.yaml")
    bad = write(tmp_path, VALID + "x: 1\n", "bad.yaml")
    code, out, err = run_cli(["validate", str(good), str(bad), str(good)], capsys)
    assert code == 2
    assert lines_of(out) == [f"ok: {good} (66 runs)"] * 2
    assert lines_of(err) == [f"{bad}:21:1: x: unknown key (allowed: name, description, bench, "
                             "output, sweep, zip, exclude, repeats, order, seed, capture, "
                             "analysis, limits, expect, metadata)"]


@pytest.mark.parametrize("libyaml", [True, False])
def test_deep_nesting_subprocess(tmp_path: Path, libyaml: bool) -> None:
    """10^5 nested brackets: one located line, no crash (libyaml's C composer segfaults)."""
    deep = write(tmp_path, "name: " + "[" * 100_000 + "]" * 100_000 + "\n", "deep.yaml")
    broken = write(tmp_path, "name: x\nsweep: [1\n", "broken.yaml")
    ctrl = write(tmp_path, "name: é\ndescription: \x01\n", "ctrl.yaml")
    prelude = "" if libyaml else "import sys; sys.modules['yaml._yaml'] = None; "
    code = prelude + "from benchctl.cli import main; main()"
    proc = subprocess.run(
        [sys.executable, "-c", code, "validate", str(deep), str(broken), str(ctrl)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    assert re.fullmatch(re.escape(str(deep)) + r":1:\d+: YAML nesting too deep",
                        lines_of(proc.stderr)[0])
    assert lines_of(proc.stderr) == [
        lines_of(proc.stderr)[0],
        lines_of(proc.stderr)[1],
        f"{ctrl}:2:14: YAML syntax error: unacceptable character #x0001 (expected printable text)",
    ]
    assert re.match(re.escape(str(broken)) + r":3:1: YAML syntax error: ", lines_of(proc.stderr)[1])


def test_usage_errors_have_no_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["validate"], capsys)
    assert code == 2 and "Traceback" not in err and "Missing argument" in err


@pytest.mark.parametrize(
    "mutate, line",
    [
        (lambda t: t + "colour: red\n", 21),
        (lambda t: t.replace("[25, 100]", "[25, 3000]"), 4),
        (lambda t: t.replace("read_mode: [pair, burst]", "read_mode: [pair, burst"), 9),
    ],
)
def test_subprocess_entry_point(tmp_path: Path, mutate: Any, line: int) -> None:
    p = write(tmp_path, mutate(VALID))
    proc = subprocess.run(
        [sys.executable, "-m", "benchctl", "validate", str(p)],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert re.fullmatch(re.escape(str(p)) + rf":{line}:\d+: .+\n", proc.stderr), proc.stderr


def test_subprocess_ok() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "benchctl", "validate", "campaigns/smoke.yaml"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (
        0, "ok: campaigns/smoke.yaml (3 runs)\n", ""
    )


def test_schema(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["schema"], capsys)
    assert code == 0
    schema = json.loads(out)
    assert schema == json.loads(json.dumps(campaign_schema()))
    props = schema["properties"]
    assert set(props) == {"name", "description", "bench", "output", "sweep", "zip", "exclude",
                          "repeats", "order", "seed", "capture", "analysis", "limits",
                          "expect", "metadata"}
    assert schema["additionalProperties"] is False
    sweep = schema["$defs"]["Sweep"]["properties"]
    assert "Hz" in sweep["odr_hz"]["description"]
    assert "bit/s" in sweep["usart_baud"]["description"]
    assert sorted(schema["required"]) == ["capture", "name", "sweep"]
    # a scalar, a list and a range are all accepted forms of a numeric axis
    text = json.dumps(sweep["odr_hz"])
    assert '"type": "number"' in text and '"type": "array"' in text and "Range" in text


# ------------------------------------------------ 1000 generated malformed campaign files

BAD_VALUES: list[Any] = [
    "abc", [], {}, [[1]], None, True, -1, 0, float("nan"), float("inf"), 10**40, "", [None],
]
# leaf paths whose every value in BAD_VALUES (except where noted) is invalid
MUTABLE_LEAVES: dict[tuple[Any, ...], list[Any]] = {
    ("name",): ["", "a b", 5, [], {}, None, True, "x" * 200, "../up"],
    ("description",): [5, [], {}, True, 1.5],
    ("sweep", "odr_hz"): ["abc", [], {}, None, True, -1, 0, 3000, 1e9, float("nan"), [25, 25],
                          {"start": 1}, {"start": 25, "stop": 100, "step": 25}],
    ("sweep", "usart_baud"): ["abc", [], None, True, -1, 0, 5, 1.5, 10**40, float("inf"),
                              {"start": 1, "stop": 2, "step": 0}, [9600, 9600]],
    ("sweep", "spi_hz"): ["abc", [], None, -1, 0, 1000, float("nan"), {"start": 1}],
    ("sweep", "axis"): ["w", 1, [], None, ["x", "x"], {}, True],
    ("sweep", "range_g"): [3, "2", [], None, 2.5, {}],
    ("sweep", "full_res"): ["yes!", 1, [], None, {}],
    ("sweep", "read_mode"): ["single", 1, [], None],
    ("sweep", "pacing"): ["fast", 0, [], None],
    ("capture", "duration_s"): ["abc", -1, 0, float("nan"), float("inf"), [], {}, True],
    ("capture", "settle_s"): ["abc", -1, float("nan"), [], {}],
    ("capture", "timeout_s"): ["abc", -1, 0, float("inf"), []],
    ("repeats",): [0, -1, "two", 1.5, [], 10**9, None],
    ("order",): ["shuffle", 1, [], None],
    ("seed",): ["abc", 1.5, [], None],
    ("output",): ["", 5, [], None],
    ("zip",): ["odr_hz", [["odr_hz"]], [["odr_hz", "usart_baud"]], [["odr_hz", "colour"]], 5],
    ("exclude",): [[{}], [{"colour": 1}], "x", [{"odr_hz": [25, 100]}], [5]],
    ("limits",): [[{"metric": "m"}], [{"max": 1}], [{"metric": "m", "max": 1, "min": 2}], "x",
                  [{"metric": "m", "max": "high"}], [{"metric": "m", "axis": "w", "max": 1}]],
    ("expect",): [[{"metric": "m", "value": 1}], [{"value": 1, "tolerance": 1}], "x",
                  [{"metric": "m", "value": "a", "tolerance": 1}],
                  [{"metric": "m", "value": 1, "tolerance": -1}],
                  [{"metric": "frames", "value": 1, "tolerance": 1, "axis": "w"}],
                  [{"metric": "frames", "value": 1, "tolerance": 1, "usart_baud": 1}],
                  [{"metric": "m", "value": 1, "tolerance_pct": 1}]],
    ("analysis",): ["x", [1], 5],
    ("bench",): [5, [], True, {"port": {"url": 5}}, {"colour": 1}, "missing.yaml", ""],
}
REQUIRED = [("name",), ("sweep",), ("capture",), ("sweep", "odr_hz"), ("sweep", "usart_baud"),
            ("sweep", "axis")]
UNKNOWN_AT = [(), ("sweep",), ("capture",), ("exclude", 0), ("limits", 0)]


def _set(doc: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _text_mutation(rng: random.Random, text: str) -> str | bytes:
    lines = text.splitlines(keepends=True)
    kind = rng.randrange(7)
    i = rng.randrange(len(lines))
    if kind == 0:  # unclosed flow collection appended after a truncation
        return "".join(lines[: rng.randrange(1, len(lines) + 1)]) + "oops: {a: [1, 2\n"
    if kind == 1:  # a tab indentation (after a closed flow list: cannot continue a scalar)
        return text + "\tbad: 1\n"
    if kind == 2:  # non-printable control character
        return text[: rng.randrange(len(text))] + "\x07" + text[rng.randrange(len(text)):]
    if kind == 3:  # random bytes with an invalid UTF-8 lead byte
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
        return text.encode()[: rng.randrange(len(text))] + b"\xff" + junk
    if kind == 4:  # duplicated top-level key
        return text + rng.choice(["name: again\n", "sweep: {}\n", "capture: {frames: 1}\n"])
    if kind == 5:  # a stray closing bracket at block level
        return "".join(lines[:i]) + "]\n" + "".join(lines[i:])
    return rng.choice(["", "- 1\n- 2\n", "42\n", "~\n", "'just a string'\n", "[" * 400 + "\n"])


def malformed_variants(n: int, seed: int = 1234) -> list[str | bytes]:
    """n campaign files, each broken by construction (seeded, reproducible)."""
    base_doc = yaml.safe_load(VALID)
    rng = random.Random(seed)
    out: list[str | bytes] = []
    while len(out) < n:
        kind = rng.randrange(4)
        doc = copy.deepcopy(base_doc)
        if kind == 0:  # wrong type / impossible value at a leaf
            path = rng.choice(list(MUTABLE_LEAVES))
            _set(doc, path, rng.choice(MUTABLE_LEAVES[path]))
        elif kind == 1:  # unknown key somewhere
            where = rng.choice(UNKNOWN_AT)
            node: Any = doc
            for key in where:
                node = node[key]
            node[rng.choice(["colour", "odr", "Duration", "extra_key", "sweep_"])] = 1
        elif kind == 2:  # required key removed
            path = rng.choice(REQUIRED)
            node = doc
            for key in path[:-1]:
                node = node[key]
            del node[path[-1]]
        else:
            out.append(_text_mutation(rng, VALID))
            continue
        text = yaml.safe_dump(doc, sort_keys=rng.random() < 0.5,
                              default_flow_style=rng.choice([None, False]))
        out.append(text)
    return out


@pytest.mark.slow
def test_1000_malformed_campaigns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    variants = malformed_variants(1000)
    assert len(variants) == 1000
    paths = []
    for i, content in enumerate(variants):
        paths.append(write(tmp_path, content, f"m{i:04d}.yaml"))
    # all at once through the real entry point: one located line per file, in order (so every
    # single file failed: a valid one would print "ok: …" on stdout instead)
    code, out, err = run_cli(["validate", *map(str, paths)], capsys)
    assert code == 2 and out == ""
    assert "Traceback" not in err and "Error:" not in err
    lines = err.splitlines()
    assert len(lines) == 1000
    pattern = re.compile(r"^(?P<file>[^\n]+?\.yaml):(?P<line>\d+):(?P<col>\d+): \S.*$")
    kinds: set[str] = set()
    for i, (p, line, content) in enumerate(zip(paths, lines, variants, strict=True)):
        m = pattern.match(line)
        assert m, (i, line)
        assert m["file"] == str(p)
        raw = content if isinstance(content, bytes) else content.encode()
        assert 1 <= int(m["line"]) <= raw.count(b"\n") + 1, (i, line)
        kinds.add(line.split(": ", 2)[1].split(":")[0][:20])
    assert len(kinds) > 30, kinds  # a wide variety of errors was exercised


def test_bench_configs_validate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    configs = sorted((REPO / "configs").glob("*.yaml"))
    code, out, err = run_cli(["validate", *map(str, configs)], capsys)
    assert code == 0, err
    assert all(re.fullmatch(r"ok: .+\.yaml \(bench config '.+'\)", ln) for ln in lines_of(out))
    assert len(lines_of(out)) == len(configs)
    bad = write(tmp_path, "name: x\nport: {url: 5}\n", "bench.yaml")
    code, _, err = run_cli(["validate", str(bad)], capsys)
    assert code == 2 and err == f"{bad}:2:13: port.url: 5: input should be a valid string\n"


json_like = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(["name", "sweep", "odr_hz", "usart_baud", "axis",
                                       "capture", "frames", "duration_s", "zip", "exclude",
                                       "bench", "port", "limits", "metric", "max", "x"]),
                      inner, max_size=5),
    max_leaves=20,
)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_any_text_never_crashes(tmp_path: Path, text: str) -> None:
    p = write(tmp_path, text.encode("utf-8", errors="surrogatepass"))
    assert validate_files([p]) in (0, 2)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=json_like)
def test_any_structure_never_crashes(tmp_path: Path, data: Any) -> None:
    doc = {"name": "fz", "sweep": data} if not isinstance(data, dict) else data
    p = write(tmp_path, yaml.safe_dump(doc))
    assert validate_files([p]) in (0, 2)


def test_validate_lists_every_error_of_a_file_in_document_order(tmp_path: Path, capsys) -> None:
    from tests.cli_helpers import run_cli

    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ncolour: red\nsweep:\n  odr_hz: [3200, 3000]\n  usart_baud: -5\n"
                   "  axis: w\ncapture: {duration_s: -1}\n", encoding="utf-8")
    code, out, err = run_cli(["validate", str(bad)], capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert [ln.split(": ", 2)[0].rsplit(":", 2)[1] for ln in lines] == ["2", "4", "5", "6", "7"]
    assert [ln.split(": ", 2)[1] for ln in lines] == [
        "colour", "sweep.odr_hz[1]", "sweep.usart_baud[0]", "sweep.axis[0]",
        "capture.duration_s"]
    assert all(ln.startswith(f"{bad}:") for ln in lines)
