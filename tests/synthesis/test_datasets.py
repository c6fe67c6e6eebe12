"""The downloader against a local HTTP server on 127.0.0.1 serving the shared data folder."""
import hashlib
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from types import SimpleNamespace

import pooch
import pytest

from synthesis import datasets, read_bvh

FILES = ["dataset-2_walk_active_001.bvh", "dataset-2_walk_normal_002.bvh"]


class RangeHandler(SimpleHTTPRequestHandler):
    """Serves files with HTTP range support; can cut the first transfer of each file short."""

    cut_after: int | None = None
    seen: dict
    ranges: list

    def log_message(self, *args):
        pass

    def do_GET(self):
        path = Path(self.translate_path(self.path))
        if not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        start = 0
        header = self.headers.get("Range")
        self.ranges.append((path.name, header))
        if header:
            start = int(header.split("=")[1].split("-")[0])
            if start >= len(data):
                self.send_response(416)
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        first = path.name not in self.seen
        self.seen[path.name] = True
        if first and self.cut_after is not None:
            self.wfile.write(body[: self.cut_after])
            self.wfile.flush()
            self.connection.shutdown(2)  # the connection drops mid-file
            return
        self.wfile.write(body)


@pytest.fixture(autouse=True)
def retry_waits(monkeypatch):
    """pooch waits 1 s, then 2 s, before it tries a failed file again: here the waits are counted, not
    slept (how long pooch waits is pooch's; that it tries again, and how often, is ours)."""
    waits = []
    monkeypatch.setattr(pooch.core, "time", SimpleNamespace(sleep=waits.append))
    return waits


@pytest.fixture
def server(real_data):
    handler = type("H", (RangeHandler,), {"seen": {}, "ranges": []})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(handler, directory=str(real_data)))
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    yield handler, f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()


def test_registry_is_the_pinned_hash_list(real_data):
    reg = datasets.registry("bandai-namco")
    assert len(reg) == 175
    shared = dict(line.split()[::-1] for line in (real_data / "SHA256SUMS").read_text().splitlines() if line.strip())
    assert {k: v.removeprefix("sha256:") for k, v in reg.items()} == shared


def test_fetch_verifies_and_caches(server, tmp_path):
    handler, url = server
    folder = datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=url, files=FILES, progress=False)
    for name in FILES:
        digest = hashlib.sha256((folder / name).read_bytes()).hexdigest()
        assert "sha256:" + digest == datasets.registry("bandai-namco")[name]
        read_bvh(folder / name)
    before = len(handler.ranges)
    datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=url, files=FILES, progress=False)
    assert len(handler.ranges) == before  # cached: nothing fetched again


def _resumed(handler, name):
    return any(n == name and r and r.startswith("bytes=") and r != "bytes=0-" for n, r in handler.ranges)


def test_a_dropped_connection_is_resumed_not_restarted(server, tmp_path):
    handler, url = server
    handler.cut_after = 150_000  # past two 64 KiB blocks
    folder = datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=url, files=FILES[:1], progress=False)
    assert _resumed(handler, FILES[0])
    digest = hashlib.sha256((folder / FILES[0]).read_bytes()).hexdigest()
    assert "sha256:" + digest == datasets.registry("bandai-namco")[FILES[0]]


def test_a_killed_download_resumes_in_the_next_run(server, real_data, tmp_path):
    handler, url = server
    part = tmp_path / "bandai-namco" / ".partial" / (FILES[0] + ".part")
    part.parent.mkdir(parents=True)
    part.write_bytes((real_data / FILES[0]).read_bytes()[:70_000])  # what a killed run left
    folder = datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=url, files=FILES[:1], progress=False)
    assert ("dataset-2_walk_active_001.bvh", "bytes=70000-") in handler.ranges
    assert (folder / FILES[0]).read_bytes() == (real_data / FILES[0]).read_bytes()
    assert not part.exists()


def test_a_corrupt_download_is_refused(tmp_path):
    bad = tmp_path / "serve"
    bad.mkdir()
    (bad / FILES[0]).write_text("not the file")
    handler = type("H", (RangeHandler,), {"seen": {}, "ranges": []})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(handler, directory=str(bad)))
    threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True).start()
    try:
        with pytest.raises(ValueError, match="SHA256|hash"):
            datasets.fetch("bandai-namco", cache_dir=tmp_path / "cache", files=FILES[:1], progress=False,
                           base_url=f"http://127.0.0.1:{httpd.server_address[1]}/")
        assert not (tmp_path / "cache" / "bandai-namco" / FILES[0]).exists()
    finally:
        httpd.shutdown()


def test_unknown_names():
    with pytest.raises(ValueError, match="unknown data set"):
        datasets.fetch("cmu")
    with pytest.raises(ValueError, match="not in data set"):
        datasets.fetch("bandai-namco", files=["nope.bvh"])


def test_no_network_is_a_clear_error_that_keeps_the_cached_files(server, tmp_path, capsys, retry_waits, monkeypatch):
    import socket
    _, url = server
    datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=url, files=FILES[:1], progress=False)
    with socket.socket() as s:  # a port nobody listens on: the connection is refused, as without a network
        s.bind(("127.0.0.1", 0))
        dead = f"http://127.0.0.1:{s.getsockname()[1]}/"
    with pytest.raises(datasets.DatasetError, match=r"cannot download dataset-2_walk_normal_002.bvh .*ConnectionError"
                                                    r".*1 of 2 files .* are kept.*GAIT_EXAGGERATION_DATA_URL"):
        datasets.fetch("bandai-namco", cache_dir=tmp_path, base_url=dead, files=FILES, progress=False)
    assert (tmp_path / "bandai-namco" / FILES[0]).exists()
    assert retry_waits == [1, 2]  # tried three times before it said so
    # through a command: one line, no traceback
    from stimuli.build_cli import main
    monkeypatch.setenv("GAIT_EXAGGERATION_DATA_URL", dead)
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path / "empty"))
    assert main(["--dataset", "bandai-namco", "--quiet", "--out", str(tmp_path / "set")]) == 2
    err = capsys.readouterr().err
    assert "\nerror: cannot download" in err and "Traceback" not in err
