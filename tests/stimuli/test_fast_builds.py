"""A set is the same byte for byte on one worker, on several and on a Dask cluster; a rebuild of the
same inputs is read from the cache, and a damaged entry is computed again, never used."""
import hashlib
import shutil
from pathlib import Path

import pytest

from stimuli import build_set, load_protocol


def digest(folder: Path) -> str:
    """Every file of a set, its manifest too (which names the code and protocol, not the machine)."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_a_set_built_on_two_workers_is_the_one_built_on_one(small, demo_walks, tmp_path):
    proto, one = small  # built on one worker
    two, status = build_set(load_protocol(proto), demo_walks, tmp_path / "two", progress=False, n_jobs=2)
    assert status == "built"
    assert digest(two.path) == digest(one.path)


def test_a_set_built_on_a_dask_cluster_is_the_one_built_on_one(small, demo_walks, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask.distributed is in the test extra")
    from joblib import parallel_config
    proto, one = small
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) \
            as cluster, distributed.Client(cluster), parallel_config(backend="dask"):
        on_dask, _ = build_set(load_protocol(proto), demo_walks, tmp_path / "dask", progress=False)
        workers = len(cluster.workers)
    assert workers == 2
    assert digest(on_dask.path) == digest(one.path)


def test_a_rebuild_of_the_same_inputs_is_read_from_the_cache_and_a_damaged_entry_is_computed_again(
        small, demo_walks, tmp_path, monkeypatch):
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path / "cache"))
    proto, one = small
    protocol = load_protocol(proto)
    first, status = build_set(protocol, demo_walks, tmp_path / "a", progress=False, cache=True)
    assert status == "built" and digest(first.path) == digest(one.path)
    kept = {kind: sorted((tmp_path / "cache" / kind).glob("*.pickle")) for kind in ("takes", "spaces", "sets")}
    assert [len(kept[k]) for k in ("takes", "spaces", "sets")] == [len(demo_walks.inputs), 1, 1]
    again, status = build_set(protocol, demo_walks, tmp_path / "b", progress=False, cache=True)
    assert status == "built from the cache" and digest(again.path) == digest(one.path)
    # a set entry cut short (a disk that lost its end): found, computed again (from the space kept), the same set
    entry = kept["sets"][0]
    entry.write_bytes(entry.read_bytes()[:-100])
    third, status = build_set(protocol, demo_walks, tmp_path / "c", progress=False, cache=True)
    assert status == "built" and digest(third.path) == digest(one.path)
    assert entry.exists() and len(entry.read_bytes()) > 100  # written whole again


def test_a_changed_setting_rebuilds_the_set_but_not_the_takes_or_the_space(small, demo_walks, tmp_path, monkeypatch):
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path / "cache"))
    proto, _ = small
    build_set(load_protocol(proto), demo_walks, tmp_path / "a", progress=False, cache=True)
    spaces = tmp_path / "cache" / "spaces"
    (space_entry,) = spaces.glob("*.pickle")
    used = space_entry.stat().st_mtime_ns
    other = tmp_path / "other.toml"
    other.write_text(Path(proto).read_text().replace("seed = 0", "seed = 1"))
    _, status = build_set(load_protocol(other), demo_walks, tmp_path / "b", progress=False, cache=True)
    assert status == "built"
    assert list(spaces.glob("*.pickle")) == [space_entry] and space_entry.stat().st_mtime_ns >= used
    assert len(list((tmp_path / "cache" / "sets").glob("*.pickle"))) == 2
    assert len(list((tmp_path / "cache" / "takes").glob("*.pickle"))) == len(demo_walks.inputs)


def test_a_changed_take_is_put_on_the_figure_again_alone(demo_walks, tmp_path, monkeypatch):
    from synthesis import GaitSpace, Motion
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path / "cache"))
    motions = demo_walks.motions[:8]
    first = GaitSpace(cache=True).fit(motions)
    takes = tmp_path / "cache" / "takes"
    assert len(list(takes.glob("*.pickle"))) == 8
    take = motions[3]
    changed = Motion(take.skeleton, take.channels * 1.0001, take.fps, take.name)  # edited a little
    second = GaitSpace(cache=True).fit(motions[:3] + [changed] + motions[4:])
    assert len(list(takes.glob("*.pickle"))) == 9  # one more: the changed take's
    assert len(list((tmp_path / "cache" / "spaces").glob("*.pickle"))) == 2
    assert second.names_ == first.names_ and not (second.scores_ == first.scores_).all()


def test_build_stimuli_with_no_cache_reads_and_keeps_nothing(small, tmp_path, monkeypatch, capsys):
    from stimuli.build_cli import main
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path / "cache"))
    proto, one = small
    assert main(["--protocol", str(proto), "--dataset", "demo", "--out", str(tmp_path / "set"), "--quiet",
                 "--no-cache", "--jobs", "1"]) == 0
    assert "built:" in capsys.readouterr().out
    assert not (tmp_path / "cache").exists()
    assert digest(tmp_path / "set") == digest(one.path)
    shutil.rmtree(tmp_path / "set")
    assert main(["--protocol", str(proto), "--dataset", "demo", "--out", str(tmp_path / "set"), "--quiet"]) == 0
    assert len(list((tmp_path / "cache" / "sets").glob("*.pickle"))) == 1
