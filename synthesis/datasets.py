"""Downloading the real walk data set, verified against hashes pinned in this package.

``fetch("bandai-namco")`` downloads the 175 straight walks of the Bandai-Namco Research Motion
Dataset 2 (CC BY-NC 4.0; Kobayashi et al., arXiv:2306.08861, 2023) from the dataset's public
repository at a pinned commit, checks each file's SHA-256 against ``data/bandai-namco-SHA256SUMS``
and keeps it in the user cache folder (``platformdirs.user_cache_dir``), or in ``cache_dir``.
Files already there and intact are not fetched again. An interrupted file download resumes where
it stopped (HTTP range request) the next time. The data files are never part of this package.

Environment: ``GAIT_EXAGGERATION_CACHE`` overrides the cache folder, ``GAIT_EXAGGERATION_DATA_URL``
the download address (a mirror holding the same files).
"""
from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass
from importlib.resources import files as package_files
from pathlib import Path
from urllib.parse import unquote, urlparse

import pooch
import requests
from tqdm.auto import tqdm

from core.cache import cache_root
from core.commands import CommandError


@dataclass(frozen=True)
class Dataset:
    name: str
    base_url: str
    hashes: str  # file under synthesis/data
    licence: str
    citation: str


DATASETS = {
    "bandai-namco": Dataset(
        "bandai-namco",
        "https://raw.githubusercontent.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset/"
        "74ead3ba1ae4696404e6086233779f60de8bf9ef/dataset/Bandai-Namco-Research-Motiondataset-2/data/",
        "bandai-namco-SHA256SUMS",
        "CC BY-NC 4.0",
        "Kobayashi et al., Motion Capture Dataset for Practical Use of AI-based Motion Editing and "
        "Stylization, arXiv:2306.08861, 2023",
    ),
}


class DatasetError(CommandError, ValueError):
    """A data set cannot be had (no network, a full disk); the message says which file and what to do."""


def registry(name: str) -> dict[str, str]:
    """File name -> 'sha256:<hex>' for a known data set."""
    ds = _dataset(name)
    text = package_files("synthesis").joinpath("data", ds.hashes).read_text()
    out = {}
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 2 or len(parts[0]) != 64:
            raise ValueError(f"{ds.hashes}:{number}: expected '<sha256> <file name>', got {line!r}")
        out[parts[1].lstrip("*")] = f"sha256:{parts[0]}"
    return out


def _dataset(name: str) -> Dataset:
    if name not in DATASETS:
        raise ValueError(f"unknown data set {name!r}; known: {', '.join(DATASETS)}")
    return DATASETS[name]


class ResumableDownloader:
    """A pooch downloader that keeps partial files and continues them with HTTP range requests.

    Partial data lives in ``partial_dir/<file name>.part`` until the file is complete; pooch then
    checks the hash of the finished file (and deletes it if it is wrong).
    """

    def __init__(self, partial_dir: Path, timeout: float = 60.0, chunk: int = 1 << 16):
        self.partial_dir = Path(partial_dir)
        self.timeout = timeout
        self.chunk = chunk

    def __call__(self, url: str, output_file, pooch_obj=None, check_only: bool = False):
        if check_only:
            resp = requests.head(url, timeout=self.timeout, allow_redirects=True)
            return resp.status_code == 200
        self.partial_dir.mkdir(parents=True, exist_ok=True)
        part = self.partial_dir / (Path(unquote(urlparse(url).path)).name + ".part")
        have = part.stat().st_size if part.exists() else 0
        headers = {"Range": f"bytes={have}-"} if have else {}
        with requests.get(url, headers=headers, stream=True, timeout=self.timeout) as resp:
            if resp.status_code == 416:  # nothing left to send: the partial file is whole
                pass
            else:
                resp.raise_for_status()
                mode = "ab" if resp.status_code == 206 and have else "wb"  # 200: the server restarted
                with open(part, mode) as out:
                    for block in resp.iter_content(self.chunk):
                        out.write(block)
                        out.flush()
        if hasattr(output_file, "write"):
            with open(part, "rb") as src:
                shutil.copyfileobj(src, output_file)
        else:
            shutil.copyfile(part, output_file)
        part.unlink()


def cache_folder(name: str, cache_dir: str | os.PathLike | None = None) -> Path:
    """Where a data set is (or will be) kept."""
    return Path(cache_dir or cache_root()) / name


def fetch(name: str = "bandai-namco", cache_dir: str | os.PathLike | None = None, base_url: str | None = None,
          files: list[str] | None = None, *, progress: bool = True) -> Path:
    """Download (or find in the cache) a data set's files, verified; returns their folder.

    files: a subset of the data set's file names (default: all). progress: a tqdm bar over files.
    Raises ValueError for an unknown name or file, or when a download does not match its hash, and
    DatasetError (a ValueError) when a file cannot be downloaded.
    """
    ds = _dataset(name)
    hashes = registry(name)
    wanted = sorted(hashes) if files is None else list(files)
    unknown = [f for f in wanted if f not in hashes]
    if unknown:
        raise ValueError(f"not in data set {name!r}: {', '.join(unknown[:5])}")
    folder = cache_folder(name, cache_dir)
    url = base_url or os.environ.get("GAIT_EXAGGERATION_DATA_URL") or ds.base_url
    store = pooch.create(path=folder, base_url=url.rstrip("/") + "/", registry=hashes, retry_if_failed=2)
    downloader = ResumableDownloader(folder / ".partial")
    pooch.get_logger().setLevel(logging.WARNING)
    for k, fname in enumerate(tqdm(wanted, desc=f"{name}", unit="file", disable=not progress)):
        try:
            store.fetch(fname, downloader=downloader)
        except (requests.RequestException, OSError) as err:
            why = err.strerror if isinstance(err, OSError) and err.strerror else type(err).__name__
            raise DatasetError(f"cannot download {fname} of the {name} data set from {url} ({why}); {k} of "
                               f"{len(wanted)} files are in {folder} and are kept (a rerun continues). Check the "
                               "network, or set GAIT_EXAGGERATION_DATA_URL to a mirror, or GAIT_EXAGGERATION_CACHE "
                               "to a folder that holds the files") from None
    return folder
