"""Tests for ``unimax data fetch`` against local HTTP servers on 127.0.0.1.

The failure-mode tests use a small synthetic folder with its own manifest, so
they run everywhere; the full-dataset tests serve the real Sword & Shield
files from ../shared/data/ase_sword_shield and are skipped where it is absent.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import os
import re
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from unimax.data import fetch as F

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "ase_sword_shield"
needs_shared = pytest.mark.skipif(
    not (SHARED / "SHA256SUMS").is_file(),
    reason=f"real Sword&Shield data not available at {SHARED} (noncommercial data is never in the repo)",
)


# --------------------------------------------------------------- test server


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.0"  # one request per connection, server closes after it

    def log_message(self, *args):  # keep test output quiet
        pass

    def do_GET(self):
        srv: _Server = self.server  # type: ignore[assignment]
        name = unquote(urlsplit(self.path).path.lstrip("/"))
        rng = self.headers.get("Range")
        with srv.lock:
            srv.requests.append((name, rng))
            nreq = len(srv.requests)
            drop = srv.drops > 0
            if drop:
                srv.drops -= 1
        if nreq > srv.max_requests:  # hard bound: a runaway client can't loop forever
            self.send_error(503, "request budget exhausted")
            return
        if srv.hang is not None:
            srv.hang.wait(5.0)
            return
        if srv.drip is not None:
            self._drip(srv)
            return
        if srv.flood:
            self._flood(srv)
            return
        path = srv.root / name
        if "/" in name or not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        if name in srv.corrupt:
            data = bytes([data[0] ^ 0xFF]) + data[1:]
        start, status = 0, 200
        if rng and srv.ranges:
            m = re.fullmatch(r"bytes=(\d+)-", rng)
            if m:
                start = int(m.group(1))
                if start >= len(data):
                    self.send_response(416)
                    self.send_header("Content-Range", f"bytes */{len(data)}")
                    self.send_header("Content-Length", "0")
                    self.end_headers()
                    return
                status = 206
        body = data[start:]
        self.send_response(status)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        if srv.ranges:
            self.send_header("Accept-Ranges", "bytes")
        self.end_headers()
        if drop:  # promise the whole body, send half, hang up
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(body)


    def _drip(self, srv) -> None:
        """One byte every 50 ms, in the headers ("head") or the body ("body", "body-unsized": without
        Content-Length): never idle long enough for a socket timeout."""
        head = b"HTTP/1.0 200 OK\r\n" + (b"" if srv.drip == "body-unsized" else b"Content-Length: 1000000\r\n") + b"\r\n"
        quick, slow = (b"", head) if srv.drip == "head" else (head, b"x" * 1000000)
        try:
            self.wfile.write(quick)
            for byte in slow:
                if srv.stop.wait(0.05):
                    return
                self.wfile.write(bytes([byte]))
                self.wfile.flush()
        except OSError:  # the client hung up: what the deadline is for
            pass

    def _flood(self, srv) -> None:
        """A 40 MB answer (for files of a few hundred bytes), with or without Content-Length; counts what got out."""
        size, piece = 40 << 20, b"y" * (1 << 16)
        self.send_response(200)
        if srv.flood == "declared":
            self.send_header("Content-Length", str(size))
        self.end_headers()
        try:
            for _ in range(size // len(piece)):
                self.wfile.write(piece)
                with srv.lock:
                    srv.sent += len(piece)
        except OSError:
            pass


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, root: Path, *, ranges=True, corrupt=(), drops=0, max_requests=1000, hang=False, drip=None, flood=None):
        super().__init__(("127.0.0.1", 0), _Handler)
        self.root = Path(root)
        self.drip = drip
        self.flood = flood
        self.sent = 0
        self.stop = threading.Event()
        self.ranges = ranges
        self.corrupt = set(corrupt)
        self.drops = drops
        self.max_requests = max_requests
        self.hang = threading.Event() if hang else None
        self.lock = threading.Lock()
        self.requests: list[tuple[str, str | None]] = []

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/"

    def requests_for(self, name: str) -> list[str | None]:
        with self.lock:
            return [r for n, r in self.requests if n == name]


@contextlib.contextmanager
def serve(root: Path, **kw):
    srv = _Server(root, **kw)
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield srv
    finally:
        if srv.hang is not None:
            srv.hang.set()
        srv.stop.set()
        srv.shutdown()
        srv.server_close()
        thread.join(5)


# ------------------------------------------------------------------ fixtures

FAST = dict(backoff=0.0, timeout=5.0)


@pytest.fixture
def synth(tmp_path):
    """A tiny dataset: a few deterministic files (one spans several read chunks) + manifest."""
    src = tmp_path / "src"
    src.mkdir()
    sizes = {"a_Motion.npy": 1000, "big_Motion.npy": 3 * F.CHUNK + 123, "one.bin": 1, "c d.yaml": 5000}
    manifest = {}
    for i, (name, size) in enumerate(sizes.items()):
        data = hashlib.sha256(f"{i}".encode()).digest() * (size // 32 + 1)
        data = data[:size]
        (src / name).write_bytes(data)
        manifest[name] = hashlib.sha256(data).hexdigest()
    return src, manifest


def _no_parts(dest: Path) -> bool:
    return not list(dest.glob(".*.part"))


# --------------------------------------------------------------------- tests


def test_shipped_manifest_shape():
    m = F.load_manifest("ase-sword-shield")
    assert len(m) == 88
    clips = [n for n in m if re.fullmatch(r"RL_Avatar_.+_Motion\.npy", n)]
    assert len(clips) == 87
    assert "dataset_reallusion_sword_shield.yaml" in m
    if (SHARED / "SHA256SUMS").is_file():
        assert m == F.parse_manifest((SHARED / "SHA256SUMS").read_text())


def test_parse_manifest_rejects_unsafe_names():
    with pytest.raises(ValueError, match="unsafe"):
        F.parse_manifest("0" * 64 + "  ../evil\n")
    with pytest.raises(ValueError, match="bad sha256"):
        F.parse_manifest("xyz  ok.npy\n")


def test_default_data_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("UNIMAX_DATA", str(tmp_path / "root"))
    assert F.default_data_dir("ase_sword_shield") == tmp_path / "root" / "ase_sword_shield"
    assert F.default_data_dir("ase-sword-shield") == tmp_path / "root" / "ase_sword_shield"
    monkeypatch.delenv("UNIMAX_DATA")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert F.default_data_dir() == tmp_path / "home" / ".cache" / "unimax" / "data" / "ase_sword_shield"


def test_synthetic_fetch_then_nothing_to_do(synth, tmp_path):
    src, manifest = synth
    dest = tmp_path / "dest"
    out = io.StringIO()
    with serve(src) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=manifest, out=out, **FAST)
        assert r.ok, r.summary()
        assert sorted(r.downloaded) == sorted(manifest)
        assert len(srv.requests) == len(manifest)
        for name in manifest:
            assert (dest / name).read_bytes() == (src / name).read_bytes()
        assert _no_parts(dest)
        assert "noncommercial" in (dest / "LICENSE-NOTE.txt").read_text().lower()
        assert F.parse_manifest((dest / "SHA256SUMS").read_text()) == manifest
        text = out.getvalue()
        assert "NONCOMMERCIAL" in text and text.index("NONCOMMERCIAL") < text.index("[1/4]")
        assert "[4/4]" in text

        again = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=manifest, out=io.StringIO(), **FAST)
        assert again.ok and again.downloaded == [] and sorted(again.skipped) == sorted(manifest)
        assert len(srv.requests) == len(manifest)  # second run made no request


def test_corrupted_file_fails_and_never_lands(synth, tmp_path):
    src, manifest = synth
    dest = tmp_path / "dest"
    bad = "big_Motion.npy"
    with serve(src, corrupt={bad}) as srv:
        r = F.fetch_dataset(
            "ase-sword-shield", dest, base_url=srv.url, manifest=manifest, hash_retries=2, out=io.StringIO(), **FAST
        )
        assert len(srv.requests_for(bad)) == 3  # first try + 2 bounded re-downloads
    assert not r.ok
    assert list(r.failed) == [bad]
    msg = r.failed[bad]
    raw = (src / bad).read_bytes()
    actual = hashlib.sha256(bytes([raw[0] ^ 0xFF]) + raw[1:]).hexdigest()  # what the server sent
    assert bad in msg and manifest[bad] in msg and actual in msg
    assert bad in r.summary()
    assert not (dest / bad).exists()
    assert _no_parts(dest)
    assert sorted(r.downloaded) == sorted(set(manifest) - {bad})


def test_stale_final_file_is_replaced(synth, tmp_path):
    src, manifest = synth
    dest = tmp_path / "dest"
    dest.mkdir()
    (dest / "one.bin").write_bytes(b"old version")
    with serve(src) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=manifest, out=io.StringIO(), **FAST)
    assert r.ok, r.summary()
    assert (dest / "one.bin").read_bytes() == (src / "one.bin").read_bytes()


@pytest.mark.parametrize("ranges", [True, False])
def test_dropped_connections_are_retried(synth, tmp_path, ranges):
    src, manifest = synth
    dest = tmp_path / "dest"
    with serve(src, drops=3, ranges=ranges) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=manifest, retries=3, out=io.StringIO(), **FAST)
        assert r.ok, r.summary()
        assert len(srv.requests) == len(manifest) + 3
        first = next(iter(manifest))
        reqs = srv.requests_for(first)
        assert len(reqs) == 4  # the first file absorbed all three drops
        if ranges and len((src / first).read_bytes()) // 2:
            assert reqs[0] is None and reqs[1] is not None and reqs[1].startswith("bytes=")  # resumed the half
    assert F.verify_dataset(dest, manifest) == {}
    assert _no_parts(dest)


def test_dropped_connection_gives_up_after_bounded_retries(synth, tmp_path):
    src, manifest = synth
    one = {"big_Motion.npy": manifest["big_Motion.npy"]}
    dest = tmp_path / "dest"
    with serve(src, drops=10**6, ranges=False) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=one, retries=2, out=io.StringIO(), **FAST)
        assert len(srv.requests) == 3
    assert not r.ok
    assert "big_Motion.npy" in r.failed and "after 3 attempts" in r.failed["big_Motion.npy"]
    assert not (dest / "big_Motion.npy").exists()


def test_resume_part_with_range(synth, tmp_path):
    src, manifest = synth
    name = "big_Motion.npy"
    data = (src / name).read_bytes()
    dest = tmp_path / "dest"
    dest.mkdir()
    half = len(data) // 2
    (dest / f".{name}.part").write_bytes(data[:half])
    with serve(src, ranges=True) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest={name: manifest[name]}, out=io.StringIO(), **FAST)
        assert srv.requests_for(name) == [f"bytes={half}-"]
    assert r.ok, r.summary()
    assert r.bytes_downloaded == len(data) - half
    assert (dest / name).read_bytes() == data
    assert _no_parts(dest)


def test_resume_part_without_range_support_restarts(synth, tmp_path):
    src, manifest = synth
    name = "big_Motion.npy"
    data = (src / name).read_bytes()
    dest = tmp_path / "dest"
    dest.mkdir()
    (dest / f".{name}.part").write_bytes(data[:1000])
    with serve(src, ranges=False) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest={name: manifest[name]}, out=io.StringIO(), **FAST)
        assert len(srv.requests_for(name)) == 1
    assert r.ok, r.summary()
    assert r.bytes_downloaded == len(data)
    assert (dest / name).read_bytes() == data


@pytest.mark.parametrize("junk", [b"garbage" * 10, None])
def test_bad_or_complete_part_is_handled(synth, tmp_path, junk):
    """A .part with wrong bytes is discarded and re-fetched; a complete one (416) is just verified."""
    src, manifest = synth
    name = "a_Motion.npy"
    data = (src / name).read_bytes()
    dest = tmp_path / "dest"
    dest.mkdir()
    (dest / f".{name}.part").write_bytes(junk if junk is not None else data)
    with serve(src, ranges=True) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest={name: manifest[name]}, out=io.StringIO(), **FAST)
        nreq = len(srv.requests_for(name))
    assert r.ok, r.summary()
    assert nreq == (2 if junk is not None else 1)
    assert (dest / name).read_bytes() == data


def test_missing_file_404_is_not_retried(synth, tmp_path):
    src, manifest = synth
    dest = tmp_path / "dest"
    m = dict(manifest, **{"absent.npy": "0" * 64})
    with serve(src) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=m, retries=5, out=io.StringIO(), **FAST)
        assert len(srv.requests_for("absent.npy")) == 1
    assert list(r.failed) == ["absent.npy"] and "404" in r.failed["absent.npy"]
    assert sorted(r.downloaded) == sorted(manifest)


def test_request_timeout_is_enforced(synth, tmp_path):
    src, manifest = synth
    one = {"one.bin": manifest["one.bin"]}
    with serve(src, hang=True) as srv:
        r = F.fetch_dataset(
            "ase-sword-shield", tmp_path / "d", base_url=srv.url, manifest=one, retries=1, backoff=0.0, timeout=0.3, out=io.StringIO()
        )
        assert len(srv.requests) == 2
    assert not r.ok and "after 2 attempts" in r.failed["one.bin"]


@pytest.mark.parametrize("where", ["body", "body-unsized", "head"])
def test_a_trickling_server_is_cut_off_at_the_deadline(synth, tmp_path, where):
    """One byte per 50 ms never trips the per-operation timeout; the per-file deadline ends it."""
    src, manifest = synth
    one = {"one.bin": manifest["one.bin"]}
    start = time.monotonic()
    with serve(src, drip=where) as srv:
        r = F.fetch_dataset(
            "ase-sword-shield", tmp_path / "d", base_url=srv.url, manifest=one, sizes={"one.bin": 10**6},
            retries=5, backoff=0.0, timeout=5.0, deadline=0.5, out=io.StringIO(),
        )
        assert len(srv.requests) == 1, "a missed deadline is not retried"
    assert time.monotonic() - start < 3.0
    assert not r.ok and re.search(r"not complete within the 0.5 s deadline", r.failed["one.bin"]), r.failed
    assert not (tmp_path / "d" / "one.bin").exists()


@pytest.mark.parametrize("flood", ["declared", "undeclared"])
def test_an_oversized_answer_is_refused_before_it_is_written(synth, tmp_path, flood):
    """40 MB for a file the list says is 1000 bytes: stopped at the expected size, not written in full and hashed."""
    src, manifest = synth
    one = {"a_Motion.npy": manifest["a_Motion.npy"]}
    dest = tmp_path / "d"
    with serve(src, flood=flood) as srv:
        r = F.fetch_dataset(
            "ase-sword-shield", dest, base_url=srv.url, manifest=one, sizes={"a_Motion.npy": 1000},
            hash_retries=1, out=io.StringIO(), **FAST,
        )
        assert len(srv.requests) == 2  # first try + 1 bounded re-download, like a hash mismatch
        time.sleep(0.2)  # let the server notice the hang-up
        assert srv.sent < 16 << 20, f"the client read {srv.sent:,} bytes of a 40 MB answer"
    assert not r.ok and "larger than the expected 1,000 bytes" in r.failed["a_Motion.npy"], r.failed
    assert not (dest / "a_Motion.npy").exists() and _no_parts(dest)


def test_a_short_file_of_the_right_size_still_needs_the_hash(synth, tmp_path):
    src, manifest = synth
    with serve(src) as srv:
        r = F.fetch_dataset("ase-sword-shield", tmp_path / "d", base_url=srv.url, manifest=manifest, sizes={n: (src / n).stat().st_size for n in manifest}, out=io.StringIO(), **FAST)
    assert r.ok, r.summary()


def test_sizes_of_unlisted_files_are_refused(synth, tmp_path):
    src, manifest = synth
    with pytest.raises(ValueError, match="sizes.*not in the manifest.*nope.bin"):
        F.fetch_dataset("ase-sword-shield", tmp_path / "d", base_url="http://127.0.0.1:9/", manifest=manifest, sizes={"nope.bin": 3}, out=io.StringIO())


def test_shipped_sizes_cover_the_manifest():
    sizes = F.load_sizes("ase-sword-shield")
    assert set(sizes) == set(F.load_manifest("ase-sword-shield"))
    assert 16_000_000 < sum(sizes.values()) < 16_200_000
    if (SHARED / "SHA256SUMS").is_file():
        assert sizes == {n: (SHARED / n).stat().st_size for n in sizes}


def test_ensure_dataset(synth, tmp_path):
    src, manifest = synth
    dest = tmp_path / "dest"
    with pytest.raises(FileNotFoundError, match="unimax data fetch ase-sword-shield"):
        F.ensure_dataset("ase-sword-shield", dest, download=False, manifest=manifest)
    with serve(src) as srv:
        got = F.ensure_dataset("ase-sword-shield", dest, base_url=srv.url, manifest=manifest, out=io.StringIO(), **FAST)
        assert got == dest and len(srv.requests) == len(manifest)
        assert F.ensure_dataset("ase-sword-shield", dest, download=False, manifest=manifest) == dest
    with serve(src, corrupt={"one.bin"}) as srv:
        with pytest.raises(F.FetchError, match="one.bin"):
            F.ensure_dataset("ase-sword-shield", tmp_path / "d2", base_url=srv.url, manifest=manifest, out=io.StringIO(), **FAST)


def test_bad_base_url_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="base-url"):
        F.fetch_dataset("ase-sword-shield", tmp_path, base_url="ftp://example.invalid/", out=io.StringIO())


# ----------------------------------------------------- full dataset and CLI


@needs_shared
def test_full_dataset_fetch_verifies_all_88(tmp_path):
    dest = tmp_path / "ase_sword_shield"
    with serve(SHARED) as srv:
        r = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, out=io.StringIO(), **FAST)
        assert r.ok, r.summary()
        assert len(r.downloaded) == 88 and len(srv.requests) == 88
        assert F.verify_dataset(dest) == {}
        again = F.fetch_dataset("ase-sword-shield", dest, base_url=srv.url, out=io.StringIO(), **FAST)
        assert again.ok and again.downloaded == [] and len(again.skipped) == 88
        assert len(srv.requests) == 88
    assert _no_parts(dest)


def _cli_main(monkeypatch, argv):
    from unimax import cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", ["unimax.data.commands"])  # siblings may not exist yet
    return cli.main(argv)


@needs_shared
def test_cli_in_process(monkeypatch, tmp_path, capsys):
    with serve(SHARED) as srv:
        rc = _cli_main(monkeypatch, ["data", "fetch", "ase-sword-shield", "--base-url", srv.url, "--dest", str(tmp_path), "--backoff", "0"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "88/88 files verified" in out and "[88/88]" in out


def test_cli_reports_failures_nonzero(monkeypatch, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    with serve(empty) as srv:
        rc = _cli_main(monkeypatch, ["data", "fetch", "ase-sword-shield", "--base-url", srv.url, "--dest", str(tmp_path / "d"), "--backoff", "0"])
        assert len(srv.requests) == 88  # 404s are not retried
    assert rc == 1
    cap = capsys.readouterr()
    assert "88 file(s) FAILED" in cap.out and "RL_Avatar_Atk_2xCombo01_Motion.npy" in cap.out
    assert "88 of 88 files failed" in cap.err
    assert not list((tmp_path / "d").glob("RL_Avatar_*"))


def test_cli_deadline_flag(monkeypatch, tmp_path, capsys):
    """``--deadline`` reaches the download: a trickling server fails the first file instead of holding it for ever."""
    empty = tmp_path / "empty"
    empty.mkdir()
    with serve(empty, drip="body-unsized", max_requests=1) as srv:
        argv = ["data", "fetch", "ase-sword-shield", "--base-url", srv.url, "--dest", str(tmp_path / "d"), "--backoff", "0", "--retries", "0"]
        rc = _cli_main(monkeypatch, argv + ["--deadline", "0.3"])
    assert rc == 1
    assert "RL_Avatar_Atk_2xCombo01_Motion.npy: FAILED: not complete within the 0.3 s deadline" in capsys.readouterr().out


def test_cli_bad_base_url_exit_2(monkeypatch, tmp_path):
    assert _cli_main(monkeypatch, ["data", "fetch", "ase-sword-shield", "--base-url", "ftp://x/", "--dest", str(tmp_path)]) == 2


def _missing_cli_modules() -> list[str]:
    from unimax import cli

    missing = []
    for mod in cli.COMMAND_MODULES:
        try:
            if importlib.util.find_spec(mod) is None:
                missing.append(mod)
        except ModuleNotFoundError:
            missing.append(mod)
    return missing


@needs_shared
@pytest.mark.skipif(bool(_missing_cli_modules()), reason=f"unimax.cli imports modules not written yet: {_missing_cli_modules()}")
def test_cli_subprocess(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with serve(SHARED) as srv:
        proc = subprocess.run(
            [sys.executable, "-m", "unimax.cli", "data", "fetch", "ase-sword-shield", "--base-url", srv.url, "--dest", str(tmp_path), "--backoff", "0"],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "88/88 files verified" in proc.stdout
