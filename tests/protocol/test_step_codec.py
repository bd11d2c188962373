"""The per-step codec (protocol/step_codec.py): both implementations give msgpack's bytes and
the vector rule's verdicts, and the compiled one answers exactly as its Python twin on any
payload, hostile ones included (every msgpack encoding of an int or a float, truncations,
trailing bytes, random bytes)."""
import math
import os
import struct

import msgpack
import numpy as np
import pytest
from hypothesis import given, strategies as st

from tests.protocol.codec_kit import NEEDS_BUILD, NEEDS_COMPILED, PACKERS, UNPACKERS, compiled
from protocol import step_codec
from protocol.codec import decode
from protocol.messages import Control, MsgType, State, Step
from protocol.vectors import fits

STATE, CONTROL = int(MsgType.STATE), int(MsgType.CONTROL)
numbers = st.one_of(st.floats(), st.integers(-2**70, 2**70), st.sampled_from([math.nan, math.inf, -0.0]))


def test_the_compiled_codec_is_built_and_used_where_there_is_a_compiler():
    if not NEEDS_BUILD:
        pytest.skip("no C compiler on this machine: the Python twin runs")
    assert compiled is not None, "pip install -e . should have built protocol._stepcodec (setup.py)"
    wanted = "python" if os.environ.get("PANTOCOSIM_PURE_PYTHON") == "1" else "compiled"
    assert step_codec.IMPLEMENTATION == wanted


@pytest.mark.parametrize("pack_step", PACKERS)
@given(k=st.integers(0, 2**63 - 1), values=st.lists(numbers, max_size=20), n=st.integers(0, 20),
       code=st.sampled_from([STATE, CONTROL]))
def test_pack_step_is_msgpack_of_the_floats_exactly_when_the_vector_fits(pack_step, k, values, n, code):
    try:
        floats = [float(v) for v in values]
    except OverflowError:  # an int beyond float range is no number of a vector
        floats = None
    ok = floats is not None and fits(floats, n)
    got = pack_step(code, k, values, n)
    assert got == (msgpack.packb([code, k, *floats]) if ok else None)
    if ok:
        m = decode(got)
        assert isinstance(m, State if code == STATE else Control) and m.k == k


@pytest.mark.parametrize("pack_step", PACKERS)
def test_pack_step_declines_what_is_not_a_step_index_or_a_sequence_of_numbers(pack_step):
    for k in (-1, 2**63, 1.0, True, None, np.int64(3)):
        assert pack_step(STATE, k, [1.0], 1) is None, k
    for values in ((v for v in [1.0]), None, 1.0, [None], [[1.0]], ["x"]):
        assert pack_step(STATE, 0, values, 1) is None, values
    # what float() takes is taken, as encode takes it
    for values in ((1.5,), np.array([1.5]), [np.float32(1.5)], [3], ["1.5"], bytearray(b"\x01")):
        assert pack_step(STATE, 0, values, 1) == msgpack.packb([STATE, 0, float(values[0])]), values


CODES_OUTSIDE_THE_CONTRACT = (-1, 128, True, False, 5.0, np.int64(5), None, "5")


@pytest.mark.parametrize("pack_step", PACKERS)
def test_pack_step_declines_a_code_that_is_not_an_exact_int(pack_step):
    """Both twins decline alike (True once became 0x01 in C and 0xc3 in Python; 5.0 raised in
    C): a code is the caller's own constant, so outside [0, 128) ints the full path answers."""
    for code in CODES_OUTSIDE_THE_CONTRACT:
        assert pack_step(code, 0, [1.0], 1) is None, code


@pytest.mark.parametrize("unpack_step", UNPACKERS)
def test_unpack_step_declines_a_code_that_is_not_an_exact_int(unpack_step):
    payload = msgpack.packb([1, 3, 1.5])
    for code in CODES_OUTSIDE_THE_CONTRACT:
        assert unpack_step(payload, code, 1) is None, code
    assert unpack_step(payload, 1, 1) == Step(3, [1.5])


class _EmptiesItsList:
    """A number whose float() empties the list holding it: the packer borrowed the list's items,
    so a packer that kept pointers across the call read freed memory (found under ASan)."""

    def __init__(self, holder: list):
        self.holder = holder

    def __float__(self):
        self.holder.clear()
        return 1.0


@pytest.mark.parametrize("pack_step", PACKERS)
def test_pack_step_survives_a_value_that_changes_the_list_it_is_in(pack_step):
    for _ in range(200):  # freed items are reused quickly: many rounds make a stale read visible
        values: list = []
        values += [_EmptiesItsList(values), 2.5, 3.5]
        out = pack_step(STATE, 0, values, 3)
        assert out is None or decode(out) == State(0, [1.0, 2.5, 3.5])
        assert values == []


@NEEDS_COMPILED
@given(values=st.lists(st.one_of(numbers, st.text(max_size=3), st.none()), max_size=6), n=st.integers(0, 6),
       k=st.one_of(st.integers(-3, 2**64), st.floats()))
def test_the_two_packers_agree_on_anything(values, n, k):
    assert compiled.pack_step(STATE, k, values, n) == step_codec.py_pack_step(STATE, k, values, n)


# --- unpacking -------------------------------------------------------------------------------

def _int_forms(v: int) -> list[bytes]:
    """Every msgpack encoding of the non-negative int v: fixint, uint8..64, int8..64."""
    forms = [bytes([v])] if v < 0x80 else []
    for tag, fmt, lo, hi in ((0xcc, ">B", 0, 2**8), (0xcd, ">H", 0, 2**16), (0xce, ">I", 0, 2**32),
                             (0xcf, ">Q", 0, 2**64), (0xd0, ">b", 0, 2**7), (0xd1, ">h", 0, 2**15),
                             (0xd2, ">i", 0, 2**31), (0xd3, ">q", 0, 2**63)):
        if lo <= v < hi:
            forms.append(bytes([tag]) + struct.pack(fmt, v))
    return forms


@st.composite
def step_payloads(draw, codes=(STATE, CONTROL)):
    """[code, k, values...] in any of msgpack's encodings, sometimes damaged."""
    n = draw(st.integers(0, 20))
    code = draw(st.sampled_from(codes))
    k = draw(st.integers(0, 2**64 - 1))
    count = n + 2
    header = draw(st.sampled_from([b for b in (bytes([0x90 | count]) if count < 16 else None,
                                               b"\xdc" + struct.pack(">H", count),
                                               b"\xdd" + struct.pack(">I", count)) if b is not None]))
    body = draw(st.sampled_from(_int_forms(code))) + draw(st.sampled_from(_int_forms(k)))
    for _ in range(n):
        x = draw(st.floats(width=32) | st.floats())
        if draw(st.booleans()):
            body += b"\xca" + struct.pack(">f", x) if math.isnan(x) or abs(x) < 3e38 else b"\xcb" + struct.pack(">d", x)
        else:
            body += b"\xcb" + struct.pack(">d", x)
    payload = header + body
    damage = draw(st.sampled_from(["none", "cut", "extra", "flip"]))
    if damage == "cut" and payload:
        payload = payload[:draw(st.integers(0, len(payload) - 1))]
    elif damage == "extra":
        payload += draw(st.binary(min_size=1, max_size=3))
    elif damage == "flip" and payload:
        i = draw(st.integers(0, len(payload) - 1))
        payload = payload[:i] + bytes([payload[i] ^ draw(st.integers(1, 255))]) + payload[i + 1:]
    return payload, code, n


@pytest.mark.parametrize("unpack_step", UNPACKERS)
@given(case=step_payloads())
def test_unpack_step_takes_only_what_decode_reads_as_that_step_with_a_fitting_vector(unpack_step, case):
    payload, code, n = case
    got = unpack_step(payload, code, n)
    try:
        m = decode(payload)
    except Exception:
        m = None
    expected = None
    if isinstance(m, (State, Control)) and int(m.type) == code:
        values = list(m.y if isinstance(m, State) else m.u)
        raw = msgpack.unpackb(payload)
        if all(type(v) is float for v in raw[2:]) and fits(values, n):
            expected = Step(m.k, values)
    assert got == expected
    if got is not None:
        assert type(got) is Step and type(got.values) is list and all(type(v) is float for v in got.values)


@NEEDS_COMPILED
@given(payload=st.binary(max_size=40), code=st.integers(0, 20), n=st.integers(0, 4),
       case=step_payloads(codes=(0, 5, 6, 127)), n_asked=st.integers(0, 21))
def test_the_two_unpackers_agree_on_any_bytes(payload, code, n, case, n_asked):
    assert compiled.unpack_step(payload, code, n) == step_codec.py_unpack_step(payload, code, n)
    payload, code, n = case
    for asked in (n, n_asked):
        assert compiled.unpack_step(payload, code, asked) == step_codec.py_unpack_step(payload, code, asked)


@pytest.mark.parametrize("unpack_step", UNPACKERS)
def test_unpack_step_declines_what_is_not_bytes(unpack_step):
    for payload in ("text", None, 5, [1]):
        assert unpack_step(payload, STATE, 0) is None
    assert unpack_step(msgpack.packb([STATE]), STATE, -1) is None
    assert unpack_step(memoryview(msgpack.packb([STATE, 3, 1.5])), STATE, 1) == Step(3, [1.5])


@NEEDS_COMPILED
@pytest.mark.processes
def test_a_run_gives_the_same_trace_with_either_codec(tmp_path):
    """The quickstart with a PD controller over real TCP, once on each codec: the same bytes
    on the wire make the same trace, bit for bit."""
    import json
    import subprocess
    import sys

    from tests.kit import ROOT
    hashes = {}
    for codec, pure in (("compiled", "0"), ("python", "1")):
        out = tmp_path / codec
        r = subprocess.run([sys.executable, "-m", "plant_server", "run", str(ROOT / "scenarios" / "quickstart.toml"),
                            "--set", "run.duration=0.5", "--set", "controller.name=pd", "--out", str(out),
                            "--no-plots", "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=300,
                           env={**os.environ, "PANTOCOSIM_PURE_PYTHON": pure})
        assert r.returncode == 0, r.stderr
        hashes[codec] = json.loads((out / "summary.json").read_text())["trace_sha256"]
    assert hashes["compiled"] == hashes["python"]
