"""benchctl.analysis.beat

Torn reads and the beat: torn-read detection and repair, the torn-event beat, the run's beat.

Modules: torn (detector and repair), estimate (beat and update rate from torn events), stats (its
numerical kernels), select (which estimator supplies the run's beat).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchctl.analysis._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "RepairedSource": ".torn",
    "TornEventSource": ".torn",
    "TornReads": ".torn",
    "detect_torn": ".torn",
    "repair": ".torn",
    "torn_indices": ".torn",
    "torn_mask": ".torn",
    "BeatEstimate": ".estimate",
    "estimate_torn_beat": ".estimate",
    "select_beat": ".select",
})

if TYPE_CHECKING:  # static checkers and IDEs see the eager imports
    from benchctl.analysis.beat.estimate import BeatEstimate, estimate_torn_beat
    from benchctl.analysis.beat.select import select_beat
    from benchctl.analysis.beat.torn import (
        RepairedSource,
        TornEventSource,
        TornReads,
        detect_torn,
        repair,
        torn_indices,
        torn_mask,
    )

__all__ = [
    "BeatEstimate",
    "RepairedSource",
    "TornEventSource",
    "TornReads",
    "detect_torn",
    "estimate_torn_beat",
    "repair",
    "select_beat",
    "torn_indices",
    "torn_mask",
]
