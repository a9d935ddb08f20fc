"""What a cached run result depends on, as one hash (the entry's key).

The key covers: the run file's identity (size, mtime in ns and the SHA-256 of its bytes: the
file has no stored checksum of its own, the journal's ``file_sha256`` is outside it), the
effective analysis settings (validated and dumped, filters included), whether and by what the
run's figures were drawn, and the code: the cache format, the benchctl version, a SHA-256 of
the benchctl package's source files (an edited checkout is another code) and the versions of
the libraries that shape the numbers or the figures.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import benchctl

#: bump when the entry layout or the meaning of a stored field changes
CACHE_FORMAT = 1
#: libraries whose versions are part of the key
LIBRARIES = ("numpy", "scipy", "h5py", "matplotlib", "pydantic", "numba")
#: bytes read at a time while hashing a run file
HASH_BLOCK = 1 << 22


def file_identity(path: Path) -> dict[str, Any]:
    """``{size, mtime_ns, sha256}`` of a file (bytes, ns, hex); OSError when unreadable."""
    st = path.stat()
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(HASH_BLOCK):
            h.update(block)
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": h.hexdigest()}


@lru_cache(maxsize=1)
def source_digest() -> str:
    """SHA-256 over the relative path and bytes of every ``*.py`` file of the package."""
    root = Path(benchctl.__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_identity() -> dict[str, Any]:
    """The code part of every key: format, benchctl version, source digest, libraries."""
    libs = {}
    for name in LIBRARIES:
        try:
            libs[name] = version(name)
        except PackageNotFoundError:
            libs[name] = None
    return {"cache_format": CACHE_FORMAT, "benchctl": benchctl.__version__,
            "source_sha256": source_digest(), "libraries": libs}


def entry_key(identity: dict[str, Any], settings: dict[str, Any], render: str | None) -> str:
    """Hex SHA-256 key of one run's result: file ``identity`` (:func:`file_identity`),
    effective analysis ``settings`` (JSON-ready) and the ``render`` function's name (None:
    no figures)."""
    doc = {"code": code_identity(), "file": identity, "settings": settings, "render": render}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()
