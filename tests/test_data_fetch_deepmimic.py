"""``unimax data fetch deepmimic-humanoid`` against a local HTTP server (files in subfolders,
as upstream), its pinned source, and ``unimax data manifest``.

The synthetic test runs everywhere; the full-dataset tests serve ../shared/data/deepmimic_humanoid
and are skipped where it is absent.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import re
import shutil
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from conftest import SHARED_DATA

from unimax.data import fetch as F
from unimax.motion.manifest import resolve_dataset

SHARED = SHARED_DATA / "deepmimic_humanoid"
needs_shared = pytest.mark.skipif(not (SHARED / "SHA256SUMS").is_file(), reason=f"DeepMimic data not available at {SHARED}")
FAST = dict(backoff=0.0, timeout=5.0)


class _Handler(SimpleHTTPRequestHandler):
    def log_message(self, *args):  # quiet
        pass

    def do_GET(self):
        self.server.paths.append(self.path)  # type: ignore[attr-defined]
        super().do_GET()


@contextlib.contextmanager
def serve(root: Path):
    """A folder over HTTP on 127.0.0.1, subfolders included (as raw.githubusercontent.com serves a tree)."""
    srv = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Handler, directory=str(root)))
    srv.paths = []  # type: ignore[attr-defined]
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield srv, f"http://127.0.0.1:{srv.server_address[1]}/"
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join(5)


def test_source_is_pinned_to_the_readme_commit():
    spec = F.get_dataset("deepmimic-humanoid")
    assert re.fullmatch(r"https://raw\.githubusercontent\.com/xbpeng/DeepMimic/[0-9a-f]{40}/data/", spec.base_url)
    assert F.DEEPMIMIC_COMMIT in spec.base_url and F.DEEPMIMIC_COMMIT in spec.license_text
    assert "MIT License" in spec.license_text
    files = F.load_manifest(spec)
    assert len(files) == 23 and "characters/humanoid3d.txt" in files
    assert len([n for n in files if n.startswith(spec.clips_under)]) == 22
    assert set(F.load_sizes(spec)) == set(files)
    readme = SHARED / "README.md"
    if readme.is_file():
        assert F.DEEPMIMIC_COMMIT in readme.read_text()


@needs_shared
def test_shipped_hashes_and_sizes_match_the_shared_copy():
    rows = [line.split() for line in (SHARED / "SHA256SUMS").read_text().splitlines() if line.strip()]
    shared = {name.removeprefix("./"): digest for digest, name in rows}
    files = F.load_manifest("deepmimic-humanoid")
    assert {n: shared[n] for n in files} == files
    assert F.load_sizes("deepmimic-humanoid") == {n: (SHARED / n).stat().st_size for n in files}


def test_nested_names_are_allowed_but_never_escape():
    F.parse_manifest("0" * 64 + "  motions/amass/humanoid3d_walk.txt\n")
    for bad in ("motions/../../etc/x", "/etc/passwd", "motions//x.txt", "motions/.hidden", "..", "motions/"):
        with pytest.raises(ValueError, match="unsafe"):
            F.parse_manifest("0" * 64 + f"  {bad}\n")


def test_synthetic_nested_fetch_writes_the_clip_manifest(tmp_path):
    src = tmp_path / "src"
    files = {"characters/c.txt": b"{}", "motions/a.txt": b"{\"Frames\": []}", "motions/sub/b.txt": b"{\"Loop\": \"none\"}"}
    for name, data in files.items():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_bytes(data)
    manifest = {n: hashlib.sha256(d).hexdigest() for n, d in files.items()}
    dest = tmp_path / "dest"
    with serve(src) as (srv, url):
        r = F.fetch_dataset("deepmimic-humanoid", dest, base_url=url, manifest=manifest, out=io.StringIO(), **FAST)
    assert r.ok, r.summary()
    assert sorted(srv.paths) == ["/characters/c.txt", "/motions/a.txt", "/motions/sub/b.txt"]
    assert all((dest / n).read_bytes() == d for n, d in files.items())
    assert not list(dest.rglob(".*.part"))
    listed = [e.path for e in resolve_dataset(dest)]  # the folder reads as a dataset through its manifest
    assert listed == [dest / "motions/a.txt", dest / "motions/sub/b.txt"]
    assert "motions/a.txt" in (dest / "deepmimic_humanoid.yaml").read_text()  # relative: moves with the data


@needs_shared
def test_full_fetch_from_local_server_verifies_all_23_then_does_nothing(tmp_path):
    dest = tmp_path / "deepmimic_humanoid"
    out = io.StringIO()
    with serve(SHARED) as (srv, url):
        r = F.fetch_dataset("deepmimic-humanoid", dest, base_url=url, out=out, **FAST)
        assert r.ok, r.summary()
        assert len(r.downloaded) == 23 and len(srv.paths) == 23
        assert F.verify_dataset(dest, "deepmimic-humanoid") == {}
        again = F.fetch_dataset("deepmimic-humanoid", dest, base_url=url, out=io.StringIO(), **FAST)
        assert again.ok and len(again.skipped) == 23 and len(srv.paths) == 23
    assert "MIT License" in (dest / F.LICENSE_FILE).read_text()
    assert "wrote" in out.getvalue() and "(22 clips)" in out.getvalue()
    entries = resolve_dataset(dest)
    assert len(entries) == 22 and all(e.path.is_file() and e.path.is_relative_to(dest) for e in entries)


@needs_shared
def test_corrupted_file_never_lands_and_no_manifest_is_written(tmp_path):
    served = tmp_path / "served"
    shutil.copytree(SHARED, served)
    walk = served / "motions" / "humanoid3d_walk.txt"
    walk.chmod(0o644)
    data = walk.read_bytes()
    walk.write_bytes(data[:100] + bytes([data[100] ^ 0x01]) + data[101:])
    dest = tmp_path / "dest"
    with serve(served) as (srv, url):
        r = F.fetch_dataset("deepmimic-humanoid", dest, base_url=url, hash_retries=1, out=io.StringIO(), **FAST)
    assert list(r.failed) == ["motions/humanoid3d_walk.txt"]
    assert F.load_manifest("deepmimic-humanoid")["motions/humanoid3d_walk.txt"] in r.failed["motions/humanoid3d_walk.txt"]
    assert not (dest / "motions" / "humanoid3d_walk.txt").exists()
    assert not list(dest.rglob(".*.part"))
    assert not (dest / "deepmimic_humanoid.yaml").exists()


def _cli(monkeypatch, argv):
    from unimax import cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", ["unimax.data.commands"])
    return cli.main(argv)


@needs_shared
def test_cli_fetch_and_manifest(monkeypatch, tmp_path, capsys):
    with serve(SHARED) as (_, url):
        assert _cli(monkeypatch, ["data", "fetch", "deepmimic-humanoid", "--base-url", url, "--dest", str(tmp_path / "d"), "--backoff", "0"]) == 0
    assert "23/23 files verified" in capsys.readouterr().out

    out = tmp_path / "m" / "deepmimic.yaml"
    assert _cli(monkeypatch, ["data", "manifest", "deepmimic-humanoid", "--dest", str(SHARED), "--out", str(out)]) == 0
    entries = resolve_dataset(out)
    assert len(entries) == 22 and all(e.path.is_relative_to(SHARED.resolve()) for e in entries)

    partial = tmp_path / "partial"
    shutil.copytree(SHARED, partial)
    (partial / "motions" / "humanoid3d_kick.txt").unlink()
    assert _cli(monkeypatch, ["data", "manifest", "deepmimic-humanoid", "--dest", str(partial), "--out", str(tmp_path / "x.yaml")]) == 2
    assert "motions/humanoid3d_kick.txt: missing" in capsys.readouterr().err
    assert not (tmp_path / "x.yaml").exists()
