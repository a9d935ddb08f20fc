"""Re-decoding a run file's raw stream bytes and checking them against the stored samples.

The report never trusts the stored samples: every run's raw stream bytes are decoded again in
the run's frame format (``spec.frame_format``; :func:`benchctl.bench.frames.decode` semantics,
incrementally, block by block, so memory stays at one int16 array plus one block) and compared
with the stored samples (the result is stated in ``RunReport.raw_check``); the *decoded*
samples are analysed. In the checked format the re-decode also counts CRC errors and frames
missing by SEQ.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from benchctl.bench.frames import frame_bytes, new_decoder
from benchctl.campaign.spec import RunSpec
from benchctl.report.compute import pool

#: Raw bytes decoded per block (a multiple of the HDF5 chunk keeps reads aligned; the decoders
#: accept any split of the input).
DECODE_BLOCK_BYTES = 3 * (1 << 22)


@dataclass
class DecodedRun:
    """Samples decoded from a run's raw bytes and how they compare with the stored ones."""

    samples: np.ndarray  # int16, LSB, decoded from raw
    frames: int
    sync_losses: int
    discarded_bytes: int
    matches_stored: bool
    check: str
    frame_format: str = "paper"
    crc_errors: int | None = None  # checked format only
    lost_frames: int | None = None  # checked format only: frames missing by SEQ


@dataclass
class _Segment:
    """Samples decoded from one byte range of ``raw/bytes`` and their check against storage."""

    samples: np.ndarray
    frames: int
    sync_losses: int
    discarded_bytes: int
    trailing_bytes: int
    first_lock_offset: int | None
    first_diff: int | None
    crc_errors: int = 0
    lost_frames: int = 0


def _frame_format(path: str) -> str:
    with h5py.File(path, "r") as f:
        text = f["spec"].attrs["json"]
    return RunSpec.model_validate_json(text.decode() if isinstance(text, bytes) else text
                                       ).frame_format


def _decode_range(path: str, start: int, stop: int, sample_offset: int,
                  frame_format: str = "paper") -> _Segment:
    """Decode ``raw/bytes[start:stop]`` with a fresh decoder, block by block, comparing each
    block with ``samples[sample_offset + k]`` as it goes (memory: the output + one block).
    ``sample_offset`` is also the stream index of the first frame (its SEQ)."""
    decoder = new_decoder(frame_format, sample_offset)
    parts: list[np.ndarray] = []
    n_out = 0
    first_diff: int | None = None
    with h5py.File(path, "r") as f:
        raw = f["raw/bytes"]
        stored = f["samples"]
        n_stored = stored.shape[0]
        for a in range(start, stop, DECODE_BLOCK_BYTES):
            block = decoder.feed(raw[a : min(a + DECODE_BLOCK_BYTES, stop)])
            if block.size:
                at = sample_offset + n_out
                if first_diff is None and at < n_stored:
                    ref = stored[at : min(at + block.size, n_stored)]
                    neq = np.flatnonzero(block[: ref.size] != ref)
                    if neq.size:
                        first_diff = at + int(neq[0])
                parts.append(block)
                n_out += block.size
    st = decoder.finish()
    samples = np.concatenate(parts) if len(parts) != 1 else parts[0]
    return _Segment(samples if parts else np.zeros(0, np.int16), st.frames, st.sync_losses,
                    st.discarded_bytes, st.trailing_bytes, st.first_lock_offset, first_diff,
                    getattr(st, "crc_errors", 0), getattr(st, "lost_frames", 0))


#: Raw streams at least this long are decoded by two processes when ``workers >= 2``.
PARALLEL_DECODE_MIN_BYTES = 64 << 20


def _decode_split(path: str, n_raw: int, frame_format: str) -> _Segment | None:
    """Decode the two halves of the stream in two processes; None when the halves cannot be
    joined exactly (then the caller decodes in one pass).

    The halves join exactly when the first half decodes completely (every byte a frame: no
    sync loss, discard, CRC error, SEQ gap or trailing byte) and the second half's decoder
    locks at its first byte: then a single decoder, still locked at the split, decodes the
    same frames.
    """
    nb = frame_bytes(frame_format)
    split = (n_raw // 2) // nb * nb
    with pool.worker_pool(1) as worker:  # leaving it kills the worker (also on a signal)
        task = worker.start(_decode_range, (path, split, n_raw, split // nb, frame_format))
        first = _decode_range(path, 0, split, 0, frame_format)
        clean = (first.frames * nb == split and first.sync_losses == 0
                 and first.first_lock_offset == 0 and first.lost_frames == 0)
        if not clean:
            return None
        second = worker.result(task)
    if second.first_lock_offset != 0 or second.discarded_bytes:
        return None
    samples = np.concatenate((first.samples, second.samples))
    del first.samples, second.samples
    diff = first.first_diff if first.first_diff is not None else second.first_diff
    return _Segment(samples, first.frames + second.frames, second.sync_losses,
                    second.discarded_bytes, second.trailing_bytes, 0, diff,
                    second.crc_errors, second.lost_frames)


def decode_and_verify(path: Path, n_stored: int, workers: int = 1) -> DecodedRun:
    """Decode ``raw/bytes`` and compare every decoded sample with the stored ``samples``.

    ``workers >= 2`` and a long stream: two processes decode the two halves (falls back to one
    pass when the halves do not join exactly, see :func:`_decode_split`). The result always
    equals a single decoder pass (:func:`benchctl.bench.frames.new_decoder` of the run's frame
    format) over the whole stream.
    """
    with h5py.File(path, "r") as f:
        n_raw = int(f["raw/bytes"].shape[0])
    fmt = _frame_format(str(path))
    seg = None
    if workers >= 2 and n_raw >= PARALLEL_DECODE_MIN_BYTES:
        seg = _decode_split(str(path), n_raw, fmt)
    if seg is None:
        seg = _decode_range(str(path), 0, n_raw, 0, fmt)
    n_out = int(seg.samples.size)
    if seg.first_diff is None and n_out == n_stored:
        check = f"raw bytes re-decoded: {n_out} samples, identical to the stored samples"
        ok = True
    elif seg.first_diff is not None:
        check = (f"raw bytes re-decoded: differ from the stored samples at sample "
                 f"{seg.first_diff} (analysis uses the re-decoded samples)")
        ok = False
    else:
        check = (f"raw bytes re-decoded: {n_out} samples, stored file has {n_stored}"
                 f" (analysis uses the re-decoded samples)")
        ok = False
    checked = fmt == "checked"
    if checked:
        check += (f"; checked frames: {seg.crc_errors} rejected for a wrong CRC, "
                  f"{seg.lost_frames} missing by SEQ")
    return DecodedRun(seg.samples, seg.frames, seg.sync_losses, seg.discarded_bytes, ok, check,
                      fmt, seg.crc_errors if checked else None,
                      seg.lost_frames if checked else None)
