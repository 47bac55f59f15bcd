"""Download and verify public motion datasets (standard library only).

The one dataset so far is the Reallusion Sword & Shield set that ASE
(nv-tlabs/ASE) ships in its GitHub repository: 87 clips
``RL_Avatar_*_Motion.npy`` plus the manifest
``dataset_reallusion_sword_shield.yaml``. The data is licensed by Reallusion
for noncommercial research use only, so unimax never ships it; it ships the
SHA-256 of every file (``ase_sword_shield.sha256``) and fetches on demand.

Guarantees of :func:`fetch_dataset`:

* every file is downloaded to ``<dest>/.<name>.part``, verified against the
  shipped SHA-256, fsynced and only then ``os.replace``-d to its final name, so
  a file under its final name is always complete and verified;
* files already present with the right hash are skipped; a leftover ``.part``
  is continued with an HTTP ``Range`` request (restarted when the server
  ignores ranges) and then verified;
* dropped connections / short reads / 5xx answers are retried a bounded number
  of times with (configurable) exponential backoff; a hash mismatch deletes the
  temp file and re-downloads a bounded number of times, then reports the file,
  the expected and the actual hash;
* every socket operation has a timeout, and every file a total deadline over all
  its attempts (a server that trickles a byte at a time never trips a timeout);
* no file is read past its expected size: the package ships the byte size of
  every file (``ase_sword_shield.sizes.txt``), so a 40 MB answer for a 180 KB
  file is stopped at 180 KB instead of being written in full and then hashed.

Other code should locate the data with :func:`default_data_dir` or, to also
download it when missing, :func:`ensure_dataset`.
"""

from __future__ import annotations

import contextlib
import hashlib
import http.client
import importlib.resources
import os
import socket
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable, Iterator, Mapping

from unimax.atomic import atomic_write_text, fsync_dir

try:  # POSIX only; without it concurrent fetches into one dir are not serialised
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "DATASETS",
    "DatasetSpec",
    "FetchError",
    "FetchResult",
    "default_data_dir",
    "ensure_dataset",
    "fetch_dataset",
    "get_dataset",
    "load_manifest",
    "load_sizes",
    "parse_manifest",
    "verify_dataset",
]

CHUNK = 1 << 16
USER_AGENT = "unimax-data-fetch/0.1 (+urllib)"
LICENSE_FILE = "LICENSE-NOTE.txt"
SUMS_FILE = "SHA256SUMS"
DATA_ENV = "UNIMAX_DATA"
# Bound for a file whose size no shipped list gives (a dataset without a sizes list, or a
# manifest passed in by hand): generous for motion data, but a runaway answer still ends.
UNLISTED_SIZE_LIMIT = 1 << 30
DEFAULT_DEADLINE = 300.0  # seconds per file, all attempts: the largest Sword&Shield file (472 KB) even at 1.6 KB/s

# Verified against the nv-tlabs/ASE repository: default branch ``main``, commit
# 28952a3d3a42434e74a9251a14725fa4e2627b57, folder
# ``ase/data/motions/reallusion_sword_shield/`` holds exactly the 88 files of the
# shipped manifest with matching SHA-256. Pinned to the commit so the bytes the
# hashes describe can never move under us.
ASE_COMMIT = "28952a3d3a42434e74a9251a14725fa4e2627b57"
ASE_SWORD_SHIELD_URL = (
    f"https://raw.githubusercontent.com/nv-tlabs/ASE/{ASE_COMMIT}/ase/data/motions/reallusion_sword_shield/"
)

ASE_SWORD_SHIELD_LICENSE = """\
Reallusion Sword & Shield motion data (as distributed with NVIDIA ASE,
https://github.com/nv-tlabs/ASE, ase/data/motions/reallusion_sword_shield/).

This motion data is provided courtesy of Reallusion,
strictly for noncommercial use. The original motion data
is available at:
https://actorcore.reallusion.com/motion/pack/studio-mocap-sword-and-shield-stunts
https://actorcore.reallusion.com/motion/pack/studio-mocap-sword-and-shield-moves

NONCOMMERCIAL RESEARCH USE ONLY. Do not redistribute these files or use them,
or models trained on them, commercially. unimax itself (Apache-2.0) does not
include this data; it was downloaded by `unimax data fetch ase-sword-shield`.
"""


# DeepMimic (xbpeng/DeepMimic, MIT): the 22 humanoid3d clips and their character file at the
# commit below; every file's SHA-256 there was checked against deepmimic_humanoid.sha256.
DEEPMIMIC_COMMIT = "1f915c52fcd4b95b5f5f15b759ae91bd81e9a801"
DEEPMIMIC_URL = f"https://raw.githubusercontent.com/xbpeng/DeepMimic/{DEEPMIMIC_COMMIT}/data/"

DEEPMIMIC_LICENSE = f"""\
DeepMimic humanoid motions (https://github.com/xbpeng/DeepMimic, commit {DEEPMIMIC_COMMIT},
data/motions/ and data/characters/humanoid3d.txt), downloaded by `unimax data fetch deepmimic-humanoid`.
They are distributed under the repository's MIT License:

MIT License

Copyright (c) 2018 Xue Bin Peng

Permission is hereby granted, free of charge, to any person obtaining a copy
of this software and associated documentation files (the "Software"), to deal
in the Software without restriction, including without limitation the rights
to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is
furnished to do so, subject to the following conditions:

The above copyright notice and this permission notice shall be included in all
copies or substantial portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR
IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY,
FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE
AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER
LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM,
OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE
SOFTWARE.
"""


class FetchError(RuntimeError):
    """A dataset file could not be downloaded and verified."""


@dataclass(frozen=True)
class DatasetSpec:
    key: str  # CLI name, e.g. "ase-sword-shield"
    dirname: str  # folder under the data root, e.g. "ase_sword_shield"
    base_url: str
    manifest_resource: str  # file inside the unimax.data package (sha256sum format)
    license_text: str
    description: str = ""
    sizes_resource: str = ""  # file inside unimax.data, "<bytes>  <name>" per line; "": sizes unknown
    # for a dataset whose upstream has no manifest: the YAML manifest written after a complete
    # fetch, listing every file under ``clips_under`` (``motions/``)
    clips_manifest: str = ""
    clips_under: str = ""


DATASETS: dict[str, DatasetSpec] = {
    "ase-sword-shield": DatasetSpec(
        key="ase-sword-shield",
        dirname="ase_sword_shield",
        base_url=ASE_SWORD_SHIELD_URL,
        manifest_resource="ase_sword_shield.sha256",
        license_text=ASE_SWORD_SHIELD_LICENSE,
        description="Reallusion Sword & Shield clips from ASE (87 clips + yaml, ~16 MB, noncommercial)",
        sizes_resource="ase_sword_shield.sizes.txt",
    ),
    "deepmimic-humanoid": DatasetSpec(
        key="deepmimic-humanoid",
        dirname="deepmimic_humanoid",
        base_url=DEEPMIMIC_URL,
        manifest_resource="deepmimic_humanoid.sha256",
        license_text=DEEPMIMIC_LICENSE,
        description="DeepMimic's humanoid3d motions (22 clips + character file, ~2.5 MB, MIT), for the humanoid",
        sizes_resource="deepmimic_humanoid.sizes.txt",
        clips_manifest="deepmimic_humanoid.yaml",
        clips_under="motions/",
    ),
}


def get_dataset(name: str) -> DatasetSpec:
    """Look a dataset up by CLI key (``ase-sword-shield``) or dir name (``ase_sword_shield``)."""
    for spec in DATASETS.values():
        if name in (spec.key, spec.dirname):
            return spec
    raise ValueError(f"unknown dataset {name!r}; known: {', '.join(DATASETS)}")


def default_data_dir(name: str = "ase_sword_shield") -> Path:
    """Where dataset ``name`` lives unless told otherwise.

    ``$UNIMAX_DATA/<dirname>`` when ``UNIMAX_DATA`` is set (it names the data
    *root*, e.g. ``UNIMAX_DATA=/work/shared/data``), else
    ``~/.cache/unimax/data/<dirname>``. ``name`` may be the CLI key
    (``ase-sword-shield``) or the dir name (``ase_sword_shield``).
    """
    try:
        dirname = get_dataset(name).dirname
    except ValueError:
        dirname = name
    root = os.environ.get(DATA_ENV)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "unimax" / "data"
    return base / dirname


# ----------------------------------------------------------------- manifests


def _parse_listing(text: str, source: str, what: str) -> Iterator[tuple[int, str, str]]:
    """(line number, value, file name) of every ``<value>  <name>`` line (sha256sum and ``du -b`` style)."""
    found = False
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(None, 1)
        if len(parts) != 2:
            raise ValueError(f"{source}:{lineno}: expected '<{what}>  <file>', got {raw!r}")
        name = parts[1].lstrip("*")
        _check_name(name)
        found = True
        yield lineno, parts[0], name
    if not found:
        raise ValueError(f"{source}: no entries")


def parse_manifest(text: str, source: str = "manifest") -> dict[str, str]:
    """Parse ``sha256sum`` output (``<hex>  <name>`` per line) into {name: hex}."""
    out: dict[str, str] = {}
    for lineno, value, name in _parse_listing(text, source, "sha256"):
        digest = value.lower()
        if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise ValueError(f"{source}:{lineno}: bad sha256 {value!r}")
        out[name] = digest
    return out


def parse_sizes(text: str, source: str = "sizes") -> dict[str, int]:
    """Parse ``<bytes>  <name>`` lines into {name: bytes}."""
    out: dict[str, int] = {}
    for lineno, value, name in _parse_listing(text, source, "bytes"):
        if not value.isdigit():
            raise ValueError(f"{source}:{lineno}: bad byte count {value!r}")
        out[name] = int(value)
    return out


def _resource_text(name: str) -> str:
    return importlib.resources.files("unimax.data").joinpath(name).read_text("utf-8")


def load_manifest(spec: DatasetSpec | str) -> dict[str, str]:
    """The shipped {file name: sha256} of a dataset."""
    if isinstance(spec, str):
        spec = get_dataset(spec)
    return parse_manifest(_resource_text(spec.manifest_resource), spec.manifest_resource)


def load_sizes(spec: DatasetSpec | str) -> dict[str, int]:
    """The shipped {file name: bytes} of a dataset ({} when it ships no sizes): how far a download may run.

    A separate list, not a column of the SHA-256 one, so that stays ``sha256sum -c`` input."""
    if isinstance(spec, str):
        spec = get_dataset(spec)
    return parse_sizes(_resource_text(spec.sizes_resource), spec.sizes_resource) if spec.sizes_resource else {}


def _check_name(name: str) -> None:
    """A relative path of plain parts ("a.npy", "motions/walk.txt"): no "..", no hidden or empty part."""
    if not name or "\\" in name or any(not part or part in (".", "..") or part.startswith(".") for part in name.split("/")):
        raise ValueError(f"refusing unsafe file name in manifest: {name!r}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_dataset(dest: str | os.PathLike, manifest: Mapping[str, str] | str = "ase-sword-shield") -> dict[str, str]:
    """Check ``dest`` against a manifest; returns {name: problem} (empty = all good)."""
    if isinstance(manifest, str):
        manifest = load_manifest(manifest)
    dest = Path(dest)
    problems: dict[str, str] = {}
    for name, expected in manifest.items():
        path = dest / name
        if not path.is_file():
            problems[name] = "missing"
            continue
        actual = _sha256(path)
        if actual != expected:
            problems[name] = f"sha256 mismatch: expected {expected}, got {actual}"
    return problems


# ------------------------------------------------------------------ download


@dataclass
class FetchResult:
    dest: Path
    total: int
    downloaded: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # name -> error message
    bytes_downloaded: int = 0

    @property
    def ok(self) -> bool:
        return not self.failed and len(self.downloaded) + len(self.skipped) == self.total

    def summary(self) -> str:
        head = (
            f"{len(self.downloaded) + len(self.skipped)}/{self.total} files verified in {self.dest} "
            f"({len(self.downloaded)} downloaded, {len(self.skipped)} already present, "
            f"{self.bytes_downloaded:,} bytes transferred)"
        )
        if not self.failed:
            return head
        lines = [head, f"{len(self.failed)} file(s) FAILED:"]
        lines += [f"  {name}: {msg}" for name, msg in self.failed.items()]
        return "\n".join(lines)


class _Retryable(Exception):
    """Transient transfer problem: worth another attempt."""


class _Fatal(Exception):
    """Permanent problem for this file (e.g. HTTP 404)."""


class _Oversized(Exception):
    """The server sent (or announced) more bytes than the file has: wrong content, like a hash mismatch."""


class _DeadlineExceeded(Exception):
    """The file's total deadline passed."""


class _Watchdog:
    """Shuts a transfer's sockets down at the file's deadline.

    A socket timeout bounds one operation, so a server sending a byte just inside it (in
    the headers or the body) would hold a read open for ever; a shut-down socket makes
    any blocked read return at once, whatever the server's pace.
    """

    def __init__(self, deadline_at: float) -> None:
        self.deadline_at = deadline_at
        self._timers: list[threading.Timer] = []

    def remaining(self) -> float:
        return self.deadline_at - time.monotonic()

    def watch(self, sock: socket.socket) -> None:
        timer = threading.Timer(max(0.0, self.remaining()), _shut_down, (sock,))
        timer.daemon = True
        timer.start()
        self._timers.append(timer)

    def cancel(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()


def _shut_down(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)


def _watched_connection(http_class: type, watch: Callable[[socket.socket], None]) -> Callable[..., http.client.HTTPConnection]:
    """A factory of ``http_class`` connections that hand their socket to ``watch`` once connected."""

    def make(*args, **kwargs) -> http.client.HTTPConnection:
        conn = http_class(*args, **kwargs)
        connect = conn.connect

        def connect_and_watch() -> None:
            connect()
            watch(conn.sock)

        conn.connect = connect_and_watch  # type: ignore[method-assign]
        return conn

    return make


class _WatchedMixin:
    """urllib handlers whose connections are watched (http and https alike, proxies included)."""

    watch: Callable[[socket.socket], None]

    def do_open(self, http_class, req, **kwargs):  # type: ignore[no-untyped-def]
        return super().do_open(_watched_connection(http_class, self.watch), req, **kwargs)  # type: ignore[misc]


class _WatchedHTTPHandler(_WatchedMixin, urllib.request.HTTPHandler):
    pass


class _WatchedHTTPSHandler(_WatchedMixin, urllib.request.HTTPSHandler):
    pass


def _opener(watchdog: _Watchdog) -> urllib.request.OpenerDirector:
    handlers = [_WatchedHTTPHandler(), _WatchedHTTPSHandler()]
    for handler in handlers:
        handler.watch = watchdog.watch
    return urllib.request.build_opener(*handlers)


def _file_url(base_url: str, name: str) -> str:
    return base_url.rstrip("/") + "/" + urllib.parse.quote(name)


@contextlib.contextmanager
def _dir_lock(dest: Path) -> Iterator[None]:
    """Serialise concurrent fetches into the same folder (blocking, POSIX)."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    with open(dest / ".fetch.lock", "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _transfer(url: str, part: Path, timeout: float, limit: int, watchdog: _Watchdog) -> tuple[int, int]:
    """One HTTP attempt into ``part`` (resuming it when possible), never past ``limit`` bytes of file
    nor the watchdog's deadline.

    Returns (bytes received this attempt, offset resumed from). Raises ``_Retryable`` for
    transient failures, ``_Fatal`` for permanent ones, ``_Oversized`` past ``limit`` and
    ``_DeadlineExceeded`` past the deadline.
    """
    try:
        return _attempt(url, part, min(timeout, max(watchdog.remaining(), 1e-3)), limit, watchdog)
    except (_Retryable, _Fatal):
        if watchdog.remaining() <= 0:  # the watchdog cut the connection: say why
            raise _DeadlineExceeded() from None
        raise
    finally:
        watchdog.cancel()


def _attempt(url: str, part: Path, timeout: float, limit: int, watchdog: _Watchdog) -> tuple[int, int]:
    """The request (a Range from the end of ``part``) and the body into ``part``; see :func:`_transfer`."""
    offset = part.stat().st_size if part.exists() else 0
    headers = {"User-Agent": USER_AGENT, "Accept-Encoding": "identity"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    req = urllib.request.Request(url, headers=headers)
    try:
        resp = _opener(watchdog).open(req, timeout=timeout)
    except urllib.error.HTTPError as err:
        err.close()
        if err.code == 416 and offset:
            # Range not satisfiable: the .part is already complete (or junk); let the hash decide.
            return 0, offset
        if err.code in (408, 425, 429) or err.code >= 500:
            raise _Retryable(f"HTTP {err.code} {err.reason}") from err
        raise _Fatal(f"HTTP {err.code} {err.reason} for {url}") from err
    except (urllib.error.URLError, OSError, http.client.HTTPException) as err:
        reason = getattr(err, "reason", err)
        raise _Retryable(f"connection failed: {reason}") from err

    received = 0
    try:
        with resp:
            status = getattr(resp, "status", None) or resp.getcode() or 200
            if offset and status == 206:
                start = _content_range_start(resp.headers.get("Content-Range"))
                if start != offset:  # server resumed from somewhere else: start over
                    part.unlink(missing_ok=True)
                    raise _Retryable(f"server answered Range bytes={offset}- with Content-Range {resp.headers.get('Content-Range')!r}")
                mode = "ab"
            else:  # 200 (or file://): full body, server ignored the range
                offset, mode = 0, "wb"
            length_header = resp.headers.get("Content-Length")
            length = int(length_header) if length_header and length_header.isdigit() else None
            if length is not None and offset + length > limit:
                raise _Oversized(f"the server announces {offset + length:,} bytes")
            with open(part, mode) as f:
                while True:
                    chunk = resp.read(CHUNK)
                    if not chunk:
                        break
                    if offset + received + len(chunk) > limit:
                        raise _Oversized(f"the server sent more than {limit:,} bytes")
                    f.write(chunk)
                    received += len(chunk)
                f.flush()
                os.fsync(f.fileno())
            if length is not None and received != length:
                raise _Retryable(f"connection dropped after {received} of {length} bytes")
    except (http.client.IncompleteRead, http.client.HTTPException, OSError, socket.timeout) as err:
        raise _Retryable(f"transfer interrupted after {received} bytes: {err!r}") from err
    return received, offset


def _content_range_start(value: str | None) -> int | None:
    # "bytes 100-199/200"
    if not value or not value.startswith("bytes "):
        return None
    try:
        return int(value[6:].split("-", 1)[0])
    except ValueError:
        return None


def _fetch_one(
    name: str,
    expected: str,
    url: str,
    dest: Path,
    *,
    retries: int,
    hash_retries: int,
    backoff: float,
    timeout: float,
    size: int | None,
    deadline: float,
) -> tuple[int, str]:
    """Download ``name`` into ``dest`` and verify it, within ``deadline`` seconds and never past
    ``size`` bytes (:data:`UNLISTED_SIZE_LIMIT` when unknown). Returns (bytes transferred, note)."""
    final = dest / name
    final.parent.mkdir(parents=True, exist_ok=True)  # names may hold folders ("motions/walk.txt")
    part = final.with_name(f".{final.name}.part")
    conn_failures = hash_failures = 0
    transferred = 0
    resumed_from = 0
    limit = UNLISTED_SIZE_LIMIT if size is None else size
    watchdog = _Watchdog(time.monotonic() + deadline)

    def missed_deadline() -> FetchError:
        have = part.stat().st_size if part.exists() else 0
        return FetchError(
            f"not complete within the {deadline:g} s deadline ({have:,} of {_size_text(size)} bytes; "
            f"the part is kept and a rerun resumes it; --deadline allows more) ({url})"
        )

    while True:
        try:
            got, offset = _transfer(url, part, timeout, limit, watchdog)
        except _DeadlineExceeded:
            raise missed_deadline() from None
        except _Fatal as err:
            part.unlink(missing_ok=True)
            raise FetchError(str(err)) from None
        except _Oversized as err:
            part.unlink(missing_ok=True)
            hash_failures += 1
            if hash_failures > hash_retries:
                raise FetchError(f"answer larger than the expected {limit:,} bytes of {name} after {hash_failures} attempt(s): {err} ({url})") from None
            continue
        except _Retryable as err:
            conn_failures += 1
            if conn_failures > retries:
                raise FetchError(f"download failed after {conn_failures} attempts: {err} ({url})") from None
            if backoff > 0:
                time.sleep(max(0.0, min(backoff * 2 ** (conn_failures - 1), 30.0, watchdog.remaining())))
            continue
        transferred += got
        if offset and not resumed_from:
            resumed_from = offset
        actual = _sha256(part) if part.exists() else hashlib.sha256(b"").hexdigest()
        if actual != expected:
            if watchdog.remaining() <= 0:  # cut off at the deadline (a body without a length): keep it to resume
                raise missed_deadline()
            part.unlink(missing_ok=True)
            hash_failures += 1
            if hash_failures > hash_retries:
                raise FetchError(
                    f"sha256 mismatch for {name} after {hash_failures} attempt(s): "
                    f"expected {expected}, got {actual} ({url})"
                )
            continue
        os.replace(part, final)
        fsync_dir(final.parent)
        note = f"resumed at {resumed_from:,} B" if resumed_from else "downloaded"
        return transferred, note


def _size_text(size: int | None) -> str:
    return "unknown" if size is None else f"{size:,}"


def fetch_dataset(
    dataset: DatasetSpec | str = "ase-sword-shield",
    dest: str | os.PathLike | None = None,
    *,
    base_url: str | None = None,
    manifest: Mapping[str, str] | None = None,
    sizes: Mapping[str, int] | None = None,
    retries: int = 4,
    hash_retries: int = 1,
    backoff: float = 0.5,
    timeout: float = 30.0,
    deadline: float = DEFAULT_DEADLINE,
    out: IO[str] | None = None,
    write_license: bool = True,
) -> FetchResult:
    """Download every file of ``dataset`` into ``dest`` and verify it.

    ``manifest`` ({file name: sha256}) replaces the shipped one (tests use small
    synthetic sets); ``base_url`` replaces the dataset's URL (a folder; file
    names are appended). ``retries`` bounds the re-tries after a transfer
    failure per file, ``hash_retries`` the re-downloads after a hash mismatch;
    the pause before the k-th retry is ``backoff * 2**(k-1)`` seconds.
    ``timeout`` bounds one socket operation, ``deadline`` one file (every attempt and
    pause together). ``sizes`` ({file name: bytes}, default: the shipped list when
    ``manifest`` is not given) caps what is read of each file; unlisted files are
    capped at :data:`UNLISTED_SIZE_LIMIT`.
    Never raises for a per-file failure: see ``FetchResult.failed``/``.ok``.
    Raises ``ValueError`` for bad arguments.
    """
    spec = get_dataset(dataset) if isinstance(dataset, str) else dataset
    out = sys.stdout if out is None else out
    files = dict(manifest) if manifest is not None else load_manifest(spec)
    for name in files:
        _check_name(name)
    sizes = dict(sizes) if sizes is not None else {} if manifest is not None else load_sizes(spec)
    unlisted = sorted(set(sizes) - set(files))
    if unlisted:
        raise ValueError(f"sizes name file(s) not in the manifest: {unlisted[:5]}")
    base_url = base_url or spec.base_url
    scheme = urllib.parse.urlsplit(base_url).scheme
    if scheme not in ("http", "https", "file"):
        raise ValueError(f"--base-url must be an http(s):// or file:// URL, got {base_url!r}")
    if retries < 0 or hash_retries < 0 or backoff < 0 or timeout <= 0 or not deadline > 0:
        raise ValueError("retries/hash_retries/backoff must be >= 0, timeout and deadline > 0")
    dest = Path(dest).expanduser() if dest is not None else default_data_dir(spec.dirname)
    if dest.exists() and not dest.is_dir():
        raise ValueError(f"destination {dest} exists and is not a directory")

    def say(msg: str) -> None:
        print(msg, file=out, flush=True)

    say("NOTE: " + _license_banner(spec))
    dest.mkdir(parents=True, exist_ok=True)
    result = FetchResult(dest=dest, total=len(files))
    with _dir_lock(dest):
        if write_license:
            atomic_write_text(dest / LICENSE_FILE, spec.license_text)
            atomic_write_text(dest / SUMS_FILE, "".join(f"{h}  {n}\n" for n, h in files.items()))
        say(f"fetching {len(files)} files from {base_url} into {dest}")
        width = len(str(len(files)))
        for i, (name, expected) in enumerate(files.items(), 1):
            tag = f"[{i:>{width}}/{len(files)}] {name}"
            final = dest / name
            if final.is_file() and _sha256(final) == expected:
                result.skipped.append(name)
                say(f"{tag}: already present, verified ({final.stat().st_size:,} B)")
                continue
            if final.exists():
                # wrong bytes under the final name (e.g. older version): replace it atomically later
                say(f"{tag}: present but hash differs, re-downloading")
            try:
                nbytes, note = _fetch_one(
                    name,
                    expected,
                    _file_url(base_url, name),
                    dest,
                    retries=retries,
                    hash_retries=hash_retries,
                    backoff=backoff,
                    timeout=timeout,
                    size=sizes.get(name),
                    deadline=deadline,
                )
            except FetchError as err:
                result.failed[name] = str(err)
                say(f"{tag}: FAILED: {err}")
                continue
            result.downloaded.append(name)
            result.bytes_downloaded += nbytes
            say(f"{tag}: {note}, verified ({final.stat().st_size:,} B, {nbytes:,} B transferred)")
    if result.ok and spec.clips_manifest:
        from unimax.data.clips_manifest import write_clips_manifest  # here: downloads need only the standard library

        written, count = write_clips_manifest(spec, dest, files)
        say(f"wrote {written} ({count} clips)")
    say(result.summary())
    return result


def _license_banner(spec: DatasetSpec) -> str:
    if spec.key == "ase-sword-shield":
        return (
            "the Sword & Shield motion data is provided courtesy of Reallusion strictly for "
            "NONCOMMERCIAL research use only (see LICENSE-NOTE.txt written next to the data; "
            "https://actorcore.reallusion.com/motion/pack/studio-mocap-sword-and-shield-stunts)."
        )
    return spec.license_text.strip().splitlines()[0]


def ensure_dataset(
    name: str = "ase-sword-shield",
    dest: str | os.PathLike | None = None,
    *,
    download: bool = True,
    out: IO[str] | None = None,
    **fetch_kwargs,
) -> Path:
    """Return the folder of a complete, verified dataset, fetching it if allowed.

    Hashes every file (~16 MB for ase-sword-shield, well under a second). With
    ``download=False`` a missing/incomplete dataset raises ``FileNotFoundError``
    telling the user to run ``unimax data fetch``; a failed download raises
    ``FetchError`` with the per-file summary.
    """
    spec = get_dataset(name)
    folder = Path(dest).expanduser() if dest is not None else default_data_dir(spec.dirname)
    manifest = fetch_kwargs.get("manifest") or load_manifest(spec)
    problems = verify_dataset(folder, manifest) if folder.is_dir() else {"*": "missing"}
    if not problems:
        return folder
    if not download:
        n = len(manifest) if "*" in problems else len(problems)
        raise FileNotFoundError(
            f"dataset {spec.key} is not complete in {folder} ({n} of {len(manifest)} files missing or bad); "
            f"run `unimax data fetch {spec.key}"
            + ("" if dest is None else f" --dest {folder}")
            + "` (or set UNIMAX_DATA to the data root)"
        )
    result = fetch_dataset(spec, folder, out=out, **fetch_kwargs)
    if not result.ok:
        raise FetchError(result.summary())
    return folder
