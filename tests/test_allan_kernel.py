"""The OADEV kernel and the phase build: same numbers as the definition, as the indexed loop
used before the slice-view rewrite and as allantools, on both backends; and the compiled loop is
vectorised, read from numba's generated LLVM IR / assembly (a check of the code, not a timing)."""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import allantools
import numpy as np
import pytest

import benchctl
from benchctl.analysis.allan.core import oadev_from_phase, phase_from_samples
from benchctl.analysis.allan.deviation import allan
from benchctl.analysis.allan.kernel import BLOCK, HAVE_NUMBA, WALK_M, ssq, ssq_numba

BACKENDS = ["numpy", "numba"] if HAVE_NUMBA else ["numpy"]
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


def _shared() -> Path:
    env = os.environ.get("BENCHCTL_SHARED")
    return Path(env) if env else Path(benchctl.__file__).resolve().parents[1].parent / "shared"


def _definition(x: np.ndarray, m: int) -> float:
    """Σ (x[i+2m] - 2x[i+m] + x[i])² straight from the definition (full-length temporaries)."""
    n = x.shape[0] - 2 * m
    if n <= 0:
        return float("nan")
    v = x[2 * m :] - 2.0 * x[m : m + n] + x[:n]
    return float(np.sum(v * v))


def _indexed_loop(x: np.ndarray, m: int) -> float:
    """The kernel as it was before the rewrite (indexed form, small-m path), compiled here as
    the reference for 'today's numbers' and as the negative control of the vector check."""
    n = x.shape[0] - 2 * m
    s = 0.0
    for i in range(n):
        v = x[i + 2 * m] - 2.0 * x[i + m] + x[i]
        s += v * v
    return s


def _vector_bodies(ir: str) -> list[str]:
    """The basic blocks of an LLVM IR module that the loop vectoriser made (``vector.body*``)."""
    blocks = re.split(r"^(?=[\w.\-]+:)", ir, flags=re.M)
    return [b for b in blocks if re.match(r"[\w.\-]*vector\.body[\w.\-]*:", b)]


def _streams_vectorised(ir: str) -> bool:
    """True when the module has vector loop bodies and each loads all three phase streams with
    wide loads (``load <N x double>``, N ≥ 2, at least three per body) without gathering
    scalar loads into vectors (``insertelement <N x double>``, which the indexed form needs)."""
    bodies = _vector_bodies(ir)
    return bool(bodies) and all(
        len(re.findall(r"load <([2-9]|\d\d+) x double>", b)) >= 3
        and "insertelement" not in b
        for b in bodies
    )


M_VALUES = [1, 2, 3, 7, 64, BLOCK - 1, BLOCK, BLOCK + 1, WALK_M - 1, WALK_M, WALK_M + 1,
            3 * WALK_M + 5]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("length", [5, 1001, 3 * BLOCK + 17, 8 * WALK_M + 123])
def test_kernel_equals_definition(backend: str, length: int) -> None:
    rng = np.random.default_rng(length)
    x = np.cumsum(rng.standard_normal(length)) + 0.1 * np.arange(length)  # phase with a ramp
    checked = 0
    for m in [*M_VALUES, (length - 1) // 2, length // 2]:
        ref = _definition(x, m)
        got = ssq(x, m, backend)
        if np.isnan(ref):
            assert np.isnan(got), (m, got)
            continue
        assert got == pytest.approx(ref, rel=1e-12), m
        checked += 1
    assert checked >= 3


@needs_numba
def test_kernel_equals_previous_indexed_loop() -> None:
    import numba

    old = numba.njit(fastmath=True)(_indexed_loop)
    x = np.cumsum(np.random.default_rng(5).standard_normal(200_003))
    for m in (1, 5, 4096, 4097, 40_000, 99_000):
        want = old(x, m)
        for backend in BACKENDS:
            assert ssq(x, m, backend) == pytest.approx(want, rel=1e-12), (m, backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_propagates(backend: str) -> None:
    """Only the sum is reassociated: a NaN phase point gives NaN, never a finite number."""
    x = np.cumsum(np.random.default_rng(1).standard_normal(3 * WALK_M))
    x[WALK_M + 10] = np.nan
    for m in (1, 100, WALK_M - 1, WALK_M):
        assert np.isnan(ssq(x, m, backend)), m


@pytest.mark.parametrize("backend", BACKENDS)
def test_empty_source_is_refused_as_before(backend: str) -> None:
    with pytest.raises(ValueError, match="empty sample source"):
        phase_from_samples(np.zeros(0), 100.0, backend=backend)


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown backend"):
        ssq(np.zeros(10), 1, "fortran")


@pytest.mark.parametrize("backend", BACKENDS)
def test_phase_is_the_mean_removed_phase_plus_a_line(backend: str) -> None:
    """One pass: the first samples' mean is removed while integrating; what is left of the mean
    is a straight line, exactly the part every second difference cancels."""
    rng = np.random.default_rng(3)
    y = -1.0 + 2e-3 * rng.standard_normal(300_007) + 1e-6 * np.cumsum(rng.standard_normal(300_007))
    fs = 400.0
    x = phase_from_samples(y, fs, chunk=70_001, backend=backend)
    ref = np.concatenate(([0.0], np.cumsum(y - y.mean()) / fs))
    k = np.arange(x.size)
    slope = np.polyfit(k, x - ref, 1)[0]
    assert abs(slope) > 0  # the first 65 536 samples' mean is not the record's
    np.testing.assert_allclose(x - ref, slope * k, rtol=0, atol=1e-10)
    assert x[0] == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_oadev_with_warmup_offset_equals_allantools(backend: str) -> None:
    """A 10 mg warm-up offset in the first 65 536 samples makes μ₀ far from μ (the phase keeps a
    line of ≈ 10 mg × T); the AVAR still equals allantools' (which removes μ) to 1e-9."""
    rng = np.random.default_rng(4)
    n = 400_000
    y = (-1.0 + 3e-3 * rng.standard_normal(n)).astype(np.float64)
    y[:65_536] += 0.010
    fs = 3200.0
    r = allan(y, fs, grid="dense", per_decade=8, backend=backend, chunk=1 << 17)
    _, ad, _, ns = allantools.oadev(y, rate=fs, data_type="freq", taus=r.tau_s)
    np.testing.assert_allclose(r.adev_g, ad, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(r.n_terms, ns)


def test_int16_source_both_backends_agree() -> None:
    y = np.random.default_rng(6).integers(-300, 300, 250_001).astype(np.int16) - 256
    fs = 3200.0
    ms = np.array([1, 3, 100, WALK_M, 60_000])
    got = {b: oadev_from_phase(phase_from_samples(y, fs, 1 / 256, 50_000, b), fs, ms, b)
           for b in BACKENDS}
    _, ad, _, _ = allantools.oadev(y / 256.0, rate=fs, data_type="freq", taus=ms / fs)
    for b, av in got.items():
        np.testing.assert_allclose(np.sqrt(av), ad, rtol=1e-9, err_msg=b)


@needs_numba
def test_compiled_kernel_is_vectorised() -> None:
    """The generated IR loads the three streams as vectors in every vectorised loop body, and
    both loops (small m; the large-m column walk) are vectorised. The indexed form of the same
    loop fails the same check (its x[i+m], x[i+2m] are scalar loads gathered into vectors), so
    the check can tell the two apart."""
    import numba

    assert ssq_numba is not None
    x = np.cumsum(np.random.default_rng(0).standard_normal(4 * WALK_M))
    ssq_numba(x, 1)
    sig = next(s for s in ssq_numba.signatures if s[0] == numba.typeof(x))
    ir = ssq_numba.inspect_llvm(sig)
    assert _streams_vectorised(ir)
    main_bodies = [b for b in _vector_bodies(ir) if not b.startswith("vec.epilog")]
    assert len(main_bodies) >= 2, "both the small-m loop and the walk are vectorised"
    if platform.machine().lower() in ("x86_64", "amd64"):
        asm = ssq_numba.inspect_asm(sig)
        assert re.search(r"\bv?(sub|add|mul)pd\b|\bvfn?m(add|sub)\w*pd\b", asm), "no packed ops"

    old = numba.njit(fastmath=True)(_indexed_loop)
    old(x, 1)
    assert not _streams_vectorised(old.inspect_llvm(old.signatures[0]))


@needs_numba
@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="x86-64 only")
def test_vectorised_for_the_baseline_x86_64_target(tmp_path: Path) -> None:
    """Compiled for the x86-64 baseline (SSE2, no AVX) in a fresh process with its own cache
    directory: ``<2 x double>`` loads and no 256-bit registers, so vectorisation does not
    depend on this machine's CPU."""
    script = (
        "import numpy as np, re\n"
        "from benchctl.analysis.allan.kernel import ssq_numba\n"
        "ssq_numba(np.zeros(1 << 17), 1)\n"
        "sig = ssq_numba.signatures[0]\n"
        "open('kernel.ll', 'w').write(ssq_numba.inspect_llvm(sig))\n"
        "print('ymm' in ssq_numba.inspect_asm(sig))\n"
    )
    env = dict(os.environ, NUMBA_CPU_NAME="x86-64", NUMBA_CPU_FEATURES="",
               NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=300, check=True, cwd=tmp_path).stdout.strip()
    assert out == "False", out  # no 256-bit registers: really the SSE2 baseline
    ir = (tmp_path / "kernel.ll").read_text()
    assert _streams_vectorised(ir)
    assert set(re.findall(r"load <(\d+) x double>", ir)) == {"2"}


def test_real_adis16405_both_backends_equal_allantools() -> None:
    """The ADIS16405 recording (../shared/realdata/adis16405_smac), three accelerometer axes,
    τ from 0.01 s to N/4 (both sides of the column walk), both backends."""
    path = _shared() / "realdata" / "adis16405_smac" / "adis16405_imu1_accel_g.csv"
    if not path.exists():
        pytest.skip(f"real recording not available: {path}")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    fs = 100.0
    ms = np.unique(np.round(np.logspace(0, np.log10(data.shape[0] // 4), 30)).astype(np.int64))
    assert ms.max() > WALK_M
    for col in range(3):
        y = data[:, col]
        _, ad, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=ms / fs)
        for b in BACKENDS:
            av = oadev_from_phase(phase_from_samples(y, fs, backend=b), fs, ms, b)
            np.testing.assert_allclose(np.sqrt(av), ad, rtol=1e-9, err_msg=f"axis {col} {b}")
