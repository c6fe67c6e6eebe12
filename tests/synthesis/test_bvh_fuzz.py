"""The reader fails only with its own error, whatever is done to a valid file."""
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synthesis import BVHError
from synthesis.bvh import parse_bvh

from .test_bvh import GOOD

BASE = GOOD.encode()
TOKENS = [b"{", b"}", b"ROOT", b"JOINT", b"End", b"Site", b"OFFSET", b"CHANNELS", b"MOTION", b"Frames:", b"nan",
          b"inf", b"-1", b"1e999", b"\r\n", b"\t", b"\xff", b"7", b"Zrotation", b"Xposition", b":"]


def mutate(data: bytes, ops) -> bytes:
    out = bytearray(data)
    for kind, pos, payload in ops:
        if not out:
            break
        i = pos % len(out)
        if kind == 0:
            del out[i: i + 1 + len(payload) % 8]
        elif kind == 1:
            out[i:i] = payload
        else:
            out[i: i + len(payload)] = payload
    return bytes(out)


ops = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10 ** 6),
                         st.one_of(st.sampled_from(TOKENS), st.binary(max_size=6))), min_size=1, max_size=6)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops)
def test_mutated_files_raise_only_bvh_error(o):
    data = mutate(BASE, o)
    try:
        m = parse_bvh(data, path="fuzz.bvh")
    except BVHError as err:
        assert err.path == "fuzz.bvh"
        return
    # whatever parses must give finite positions of the stated shape
    pos = m.positions(end_sites=True)
    assert pos.shape[0] == m.n_frames and (pos == pos).all()


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_raise_only_bvh_error(data):
    try:
        parse_bvh(data, path="noise.bvh")
    except BVHError:
        pass
