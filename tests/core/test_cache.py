"""core.cache keeps a value under its key, and never hands back a damaged or half-written entry."""
import os

import numpy as np
import pytest

from core.cache import Cache, code_digest, key_of

pytestmark = pytest.mark.quick


def test_a_value_comes_back_as_it_was_put(tmp_path):
    cache = Cache("things", root=tmp_path)
    value = {"a": np.arange(5.0), "b": [1, "two"]}
    cache.put("k1", value)
    back = cache.get("k1")
    np.testing.assert_array_equal(back["a"], value["a"])
    assert back["b"] == value["b"] and cache.get("other") is None


@pytest.mark.parametrize("damage", ["flip a byte", "cut short", "empty", "no header"])
def test_a_damaged_or_half_written_entry_is_found_deleted_and_never_used(tmp_path, damage):
    cache = Cache("things", root=tmp_path)
    cache.put("k", list(range(1000)))
    path = tmp_path / "things" / "k.pickle"
    data = path.read_bytes()
    head = data.index(b"\n") + 1
    if damage == "flip a byte":
        data = data[:-10] + bytes([data[-10] ^ 0xFF]) + data[-9:]
    elif damage == "cut short":  # a writer killed mid-way (an entry is renamed whole, but a disk may lie)
        data = data[:head + (len(data) - head) // 2]
    elif damage == "empty":
        data = b""
    else:
        data = data[head:]
    path.write_bytes(data)
    assert cache.get("k", "missing") == "missing"
    assert not path.exists()
    made = []
    assert cache.get_or_make("k", lambda: made.append(1) or "made again") == "made again" and made == [1]
    assert cache.get("k") == "made again"


def test_a_cache_that_cannot_be_written_is_skipped_not_a_failure(tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    cache = Cache("things", root=blocked)
    cache.put("k", 1)  # no error: the result is only computed again next time
    assert cache.get("k") is None


def test_a_disabled_cache_keeps_nothing(tmp_path):
    cache = Cache("things", root=tmp_path, enabled=False)
    cache.put("k", 1)
    assert cache.get("k") is None and not (tmp_path / "things").exists()


def test_only_the_newest_entries_of_a_kind_are_kept(tmp_path):
    cache = Cache("things", root=tmp_path, keep=3)
    for i in range(5):
        cache.put(f"k{i}", i)
        path = tmp_path / "things" / f"k{i}.pickle"
        os.utime(path, (1000 + i, 1000 + i))  # their order of use, whatever the clock's resolution
    cache.put("k5", 5)
    kept = sorted(p.stem for p in (tmp_path / "things").glob("*.pickle"))
    assert kept == ["k3", "k4", "k5"]


def test_keys_change_with_any_part_and_code_digests_with_the_code():
    assert key_of("a", b"x", {"n": 1}) == key_of("a", b"x", {"n": 1})
    assert len({key_of("a", b"x", {"n": 1}), key_of("a", b"x", {"n": 2}), key_of("a", b"y", {"n": 1}),
                key_of("ab", b"", {"n": 1})}) == 4
    assert code_digest("core") != code_digest("core", "synthesis")
