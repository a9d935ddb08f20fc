"""``AnalysisSettings``: the campaign's ``analysis:`` section (pydantic, documented defaults)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from benchctl.analysis.filters.spec import FilterSpec

TermName = Literal["Q", "N", "B", "K", "R"]


class AnalysisSettings(BaseModel):
    """Every knob of the analysis pipeline. Frequencies in Hz, times in s."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # PSD
    nperseg: int = Field(16384, ge=16, description="Welch segment length, samples (Hann window)")
    overlap: float = Field(0.5, ge=0.0, lt=1.0, description="Welch segment overlap, fraction")
    density_band_hz: tuple[float, float] | None = Field(
        None, description="noise-density band (low, high), Hz; default: density_band_fraction"
    )
    density_band_fraction: tuple[float, float] = Field(
        (0.02, 0.4),
        description="default band as fractions of the signal Nyquist "
        "(min(frame rate, update rate)/2)",
    )
    density_line_alpha: float = Field(
        0.01, gt=0, lt=1, description="chance that white noise puts a line (left out of the "
        "noise density) anywhere in the density band"
    )
    # lines and combs
    peak_prominence_db: float = Field(
        10.0, gt=0, description="line threshold above the running-median floor, dB"
    )
    peak_median_window_bins: int = Field(
        101, ge=3, description="running-median window of the noise floor, PSD bins"
    )
    max_lines: int = Field(500, ge=3, description="strongest lines kept for the comb search")
    comb_min_spacing_hz: float | None = Field(
        None, gt=0, description="shortest comb spacing searched, Hz (default: 8 bins of the "
        "finest comb PSD)"
    )
    comb_max_spacing_hz: float | None = Field(
        None, gt=0,
        description="longest comb spacing searched, Hz (default: band top / comb_min_teeth)"
    )
    comb_bins_per_spacing: float = Field(
        16.0, ge=4, description="comb PSD bins wanted per shortest spacing (sets its resolution)"
    )
    comb_min_segments: int = Field(
        4, ge=1, description="fewest averaged Welch segments in the comb PSD"
    )
    comb_max_nperseg: int = Field(
        1 << 17, ge=256, description="largest comb-PSD segment, samples"
    )
    comb_alpha: float = Field(
        0.01, gt=0, lt=1, description="largest p-value of a reported comb (the search over all "
        "spacings included)"
    )
    comb_min_teeth: int = Field(4, ge=3, description="fewest teeth of a reported comb")
    comb_max_teeth: int = Field(64, ge=8, description="harmonics examined per trial spacing")
    torn_comb_min_events: int = Field(
        20, ge=3, description="torn reads needed before the torn-event spectrum is searched"
    )
    repair_torn: bool = Field(
        True, description="replace torn reads by the previous sample before PSD and Allan (runs)"
    )
    # --- beat, alias and raw/repaired analysis (torn-event beat, benchctl.analysis.beat) ---
    analyse_raw: bool = Field(
        True, description="runs: also analyse the raw record (torn spikes kept): PSD, ADEV, fits"
    )
    beat_odr_window: tuple[float, float] = Field(
        (0.9, 1.1), description="update rates allowed when resolving the beat's alias, as"
        " fractions of the nominal ODR (low, high)"
    )
    beat_alpha: float = Field(
        1e-3, gt=0, lt=1, description="false-alarm probability of the torn-event line search"
    )
    beat_tolerance: float = Field(
        0.02, ge=0, description="measured beat agrees with the predicted one within this"
        " fraction of the predicted beat ..."
    )
    beat_tolerance_update: float = Field(
        0.002, ge=0, description="... or within this fraction of the predicted update rate"
        " (the larger applies)"
    )

    @model_validator(mode="after")
    def _beat_window(self) -> AnalysisSettings:
        if not 0 < self.beat_odr_window[0] < self.beat_odr_window[1]:
            raise ValueError("beat_odr_window must be (low, high) with 0 < low < high")
        return self

    # --- end of the beat block ---
    # Allan
    tau_grid: Literal["octave", "decade", "dense"] = Field("octave", description="τ grid kind")
    tau_per_decade: int = Field(10, ge=1, le=100, description="τ per decade for the dense grid")
    tau_cap_fraction: float = Field(
        0.25, gt=0, le=0.5, description="largest τ as a fraction of the record (N/4)"
    )
    confidence: float = Field(0.683, gt=0, lt=1, description="two-sided CI level of ADEV bounds")
    # fits
    fit_terms: tuple[TermName, ...] = Field(
        ("Q", "N", "B", "K", "R"), description="IEEE 952 terms fitted"
    )
    fit_min_updates: float = Field(
        4.0, ge=0, description="exclude τ below this many update periods when reads oversample"
    )
    fit_min_tau_s: float | None = Field(None, gt=0, description="extra lower τ limit, s")
    fit_max_tau_s: float | None = Field(None, gt=0, description="upper τ limit, s")
    # noise-reduction filters (docs/analysis/filters.md)
    filters: tuple[FilterSpec, ...] = Field(
        (), description="filters applied to the analysed record, each analysed like it"
    )
    # engineering
    chunk_samples: int = Field(
        1 << 22, ge=1024, description="block size for chunked sources, samples"
    )
    allan_backend: Literal["auto", "numba", "numpy"] = Field(
        "auto", description="OADEV kernel (auto: numba when installed)"
    )

    @model_validator(mode="after")
    def _bands(self) -> AnalysisSettings:
        lo, hi = self.density_band_fraction
        if not 0 <= lo < hi <= 1:
            raise ValueError("density_band_fraction must be 0 <= low < high <= 1")
        if self.density_band_hz is not None and not 0 <= self.density_band_hz[0] < (
            self.density_band_hz[1]
        ):
            raise ValueError("density_band_hz must be (low, high) with 0 <= low < high")
        return self
