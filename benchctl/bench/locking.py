"""One benchctl process per bench: an OS-level lock (``fcntl.flock``) per port URL.

The lock file lives in the first usable of ``$BENCHCTL_LOCK_DIR``, ``$XDG_RUNTIME_DIR/benchctl``,
``/tmp/benchctl-locks-<uid>`` (all writable without privileges; ``/var/lock`` is root-only on
most systems, so it is not used). The default directories must be this user's own (0700, not
a symlink); lock files are opened with ``O_NOFOLLOW`` and must be regular files of this user
with one link, so a planted symlink or hard link is refused instead of truncated. The file
name is derived from the port URL; a local device path is resolved first, so
``/dev/serial/by-id/…`` and the ``/dev/ttyUSB0`` it points to share one lock. While held,
the file contains JSON ``{pid, host, started, url, bench}`` of the holder.

``flock`` locks vanish with their holder, so a crashed or ``kill -9``'d process never blocks a
bench: the next process gets the lock, and when the recorded pid is no longer running it says
it took over a stale lock. A clean release empties the file first.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import ipaddress
import json
import os
import re
import socket
import stat
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from benchctl.bench.clock import utc_now_iso
from benchctl.errors import BenchLocked, BenchUnavailable

#: Parent of the default lock directory ``benchctl-locks-<uid>`` (tests point it elsewhere).
TMP_BASE = Path("/tmp")
#: Flags for opening a lock file: never follow a symlink, never block on a FIFO.
_OPEN_FLAGS = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)


def lock_dir() -> Path:
    """The directory for lock files.

    ``$BENCHCTL_LOCK_DIR`` is used as given (created if missing). The defaults,
    ``$XDG_RUNTIME_DIR/benchctl`` and ``/tmp/benchctl-locks-<uid>``, are created with mode 0700
    and must be a real directory (not a symlink) owned by this user; group/other access is
    removed. Raises BenchUnavailable (exit 3) otherwise.
    """
    env = os.environ.get("BENCHCTL_LOCK_DIR")
    if env:
        d = Path(env)
        try:
            d.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError as exc:
            raise BenchUnavailable(f"cannot create lock directory {d}: {exc.strerror}") from exc
        return d
    if os.environ.get("XDG_RUNTIME_DIR"):
        d = Path(os.environ["XDG_RUNTIME_DIR"]) / "benchctl"
    else:
        d = TMP_BASE / f"benchctl-locks-{os.getuid()}"
    _private_dir(d)
    return d


def _private_dir(d: Path) -> None:
    """Create *d* (0700) or check that it is this user's own directory; BenchUnavailable if not."""
    try:
        d.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.mkdir(d, 0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise BenchUnavailable(f"cannot create lock directory {d}: {exc.strerror}") from exc
    st = os.lstat(d)
    hint = "remove it or set BENCHCTL_LOCK_DIR"
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise BenchUnavailable(f"lock directory {d} is not a directory (a symlink or a file); "
                               f"refusing to use it ({hint})")
    if st.st_uid != os.getuid():
        raise BenchUnavailable(f"lock directory {d} is owned by uid {st.st_uid}, not by you "
                               f"(uid {os.getuid()}); refusing to use it ({hint})")
    if st.st_mode & 0o077:
        try:
            os.chmod(d, 0o700, follow_symlinks=False)
        except OSError as exc:
            raise BenchUnavailable(f"lock directory {d} has mode {st.st_mode & 0o777:o} and "
                                   f"cannot be made private: {exc.strerror}") from exc


def open_lock_file(path: Path) -> int:
    """Open (create) a lock file safely; returns the fd.

    Refuses (BenchUnavailable, exit 3) a symlink, anything but a regular file, a file with
    more than one hard link and a file owned by another user, so a lock can never truncate or
    write a file it does not own.
    """
    try:
        fd = os.open(path, _OPEN_FLAGS, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BenchUnavailable(f"lock file {path} is a symbolic link; refusing to follow it "
                                   "(remove it)") from None
        raise BenchUnavailable(f"cannot open lock file {path}: {exc.strerror}") from exc
    try:
        st = os.fstat(fd)
        problem = None
        if not stat.S_ISREG(st.st_mode):
            problem = "is not a regular file"
        elif st.st_nlink != 1:
            problem = f"has {st.st_nlink} hard links"
        elif st.st_uid != os.getuid():
            problem = f"is owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
        if problem:
            raise BenchUnavailable(f"lock file {path} {problem}; refusing to use it (remove it)")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


#: Schemes whose URL names a TCP server ``host:port`` (the same server, whatever the scheme).
NETWORK_SCHEMES = ("rfc2217", "socket")
_LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback")


def _canonical_host(host: str) -> str:
    """Lower-case host without a trailing dot; every loopback name or address (localhost,
    127.0.0.0/8, ::1) is ``127.0.0.1``; an IP literal in its normal form. Other names are
    compared as written (no DNS lookup)."""
    h = host.strip("[]").rstrip(".").lower()
    if h in _LOOPBACK_NAMES:
        return "127.0.0.1"
    try:
        ip = ipaddress.ip_address(h)
    except ValueError:
        return h
    if ip.is_loopback:
        return "127.0.0.1"
    mapped = getattr(ip, "ipv4_mapped", None)
    return str(mapped or ip)


def lock_key(url: str) -> str:
    """The canonical identity of a port: a resolved device path; for ``rfc2217://`` and
    ``socket://`` the server as ``tcp://<host>:<port>`` (host canonical, see
    :func:`_canonical_host`; URL options ignored: they do not change the server); for a
    labgrid place ``labgrid://<host>:<port>/<place>`` (host canonical, the coordinator's
    default port filled in, ``?resource=`` ignored: a place is acquired whole); else the URL
    itself."""
    if url.startswith("/"):
        return os.path.realpath(url)
    text = url.strip()
    parts = urlsplit(text)
    if parts.scheme.lower() == "labgrid" and parts.path.strip("/"):
        from benchctl.bench.config import coordinator_address

        host, _, port = coordinator_address(parts.netloc or None).rpartition(":")
        return f"labgrid://{_canonical_host(host)}:{port}/{parts.path.strip('/')}"
    if parts.scheme.lower() in NETWORK_SCHEMES and parts.hostname:
        try:
            port = parts.port
        except ValueError:
            return text
        if port is not None:
            return f"tcp://{_canonical_host(parts.hostname)}:{port}"
    return text


def lock_path(url: str, directory: Path | None = None) -> Path:
    """Lock file for a port URL: a readable slug plus a short hash of the canonical key."""
    key = lock_key(url)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", key).strip("_")[:48] or "port"
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return (directory or lock_dir()) / f"{slug}-{digest}.lock"


def pid_alive(pid: int) -> bool:
    """True if a process with this pid exists on this host."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_holder(fd: int) -> dict[str, Any] | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = os.read(fd, 4096)
        obj = json.loads(raw) if raw.strip() else None
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def _describe(holder: dict[str, Any] | None) -> str:
    if not holder:
        return "another process (no holder recorded yet)"
    return (
        f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')}"
        + (f" (bench '{holder['bench']}')" if holder.get("bench") else "")
    )


@dataclass
class BenchLock:
    """An acquired lock on one port; release with :meth:`release` (or use as a context)."""

    url: str
    path: Path
    fd: int
    stale: dict[str, Any] | None  # the previous holder's record when it was taken over

    def release(self) -> None:
        """Empty the file, unlock and close (idempotent)."""
        if self.fd < 0:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self.fd, 0)
        with contextlib.suppress(OSError):
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = -1

    def __enter__(self) -> BenchLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire(url: str, bench_name: str = "", directory: Path | None = None) -> BenchLock:
    """Take the lock of port *url* without waiting.

    Raises :class:`BenchLocked` (exit 3) naming the holder pid when another process has it.
    """
    path = lock_path(url, directory)
    fd = open_lock_file(path)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        holder = _read_holder(fd)
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise BenchLocked(
                f"bench '{bench_name or url}' ({url}) is locked by {_describe(holder)}; "
                f"lock file {path}"
            ) from None
        raise BenchUnavailable(f"cannot lock {path}: {exc.strerror}") from exc
    previous = _read_holder(fd)
    # A record left in the file means its writer never released: it died holding the lock.
    stale = previous if previous and previous.get("pid") is not None else None
    record = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": utc_now_iso(),
        "url": url,
        "bench": bench_name,
        "argv": sys.argv[:8],
    }
    with contextlib.suppress(OSError):  # the holder record is informative; flock is the lock
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps(record) + "\n").encode())
        os.fsync(fd)
    return BenchLock(url=url, path=path, fd=fd, stale=stale)


def holder_of(url: str, directory: Path | None = None) -> dict[str, Any] | None:
    """The record of the live process holding *url*'s lock in this lock directory (never
    this process), None when nobody holds it. Looks only: creates no lock file."""
    path = lock_path(url, directory)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK
                     | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return None
            holder = _read_holder(fd) or {}
            return None if holder.get("pid") == os.getpid() else holder
        return None
    finally:
        os.close(fd)


def stale_message(lock: BenchLock) -> str | None:
    """A one-line note when *lock* was taken over from a dead holder, else None."""
    if lock.stale is None:
        return None
    pid, host = lock.stale.get("pid"), lock.stale.get("host")
    here = host == socket.gethostname()
    state = (
        "is not running"
        if here and isinstance(pid, int) and not pid_alive(pid)
        else "no longer holds it"
    )
    return (
        f"took over a stale lock on {lock.url}: recorded holder pid {pid} on {host} "
        f"(since {lock.stale.get('started')}) {state}"
    )


@contextlib.contextmanager
def lock_all(
    ports: Sequence[tuple[str, str]],
    *,
    directory: Path | None = None,
    on_stale: Callable[[str], None] | None = None,
) -> Iterator[list[BenchLock]]:
    """Lock every ``(url, bench name)`` before anything starts; all or nothing.

    Locks are taken in a fixed (sorted) order; if one is busy, those already taken are released
    and :class:`BenchLocked` propagates.
    """
    held: list[BenchLock] = []
    try:
        for url, name in sorted(ports, key=lambda p: lock_key(p[0])):
            lk = acquire(url, name, directory)
            held.append(lk)
            msg = stale_message(lk)
            if msg and on_stale:
                on_stale(msg)
        yield held
    finally:
        for lk in reversed(held):
            lk.release()
