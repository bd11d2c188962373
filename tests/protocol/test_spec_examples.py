"""protocol/SPEC.md against the code, so that the document cannot drift from it.

- every ```hex block of SPEC.md is one whole frame that decodes (FrameBuffer + decode) to
  the message named on the line before it and re-encodes to the very same bytes, and the
  ```text breakdown after it shows those bytes at the offsets it claims;
- the authenticated HELLO example carries HMAC-SHA256(token, nonce) for the token named
  on its line and the nonce of the SERVER_HELLO example;
- the tables marked `<!-- spec-table: ... -->` list exactly what the code defines: the
  type codes (MsgType), the ERROR codes (errors.REMOTE_ERRORS_BY_CODE), the transition
  table (lockstep.TRANSITIONS), the state after WELCOME by role, the keys of every map
  message in the order the codec sends them, with the required/optional split and the
  defaults the decoder applies, and every REJECT code the plant server uses.
"""
from __future__ import annotations

import re
import struct
from pathlib import Path

import msgpack
import pytest

from protocol import errors as E
from protocol import lockstep
from protocol.auth import auth_tag
from protocol.codec import decode, encode
from protocol.framing import FrameBuffer, frame
from protocol.lockstep import TRANSITIONS, Side, St
from protocol.messages import (
    PROTOCOL, ROLES, Activate, Bye, ControlSignal, Deactivate, Error, Hello, MsgType, Notice, Reject,
    ServerHello, Signal, Swap, SwapResult, Welcome,
)

ROOT = Path(__file__).resolve().parents[2]
SPEC_PATH = ROOT / "protocol" / "SPEC.md"
SPEC = SPEC_PATH.read_text(encoding="utf-8")
LINES = SPEC.splitlines()
NAMES = {t.name for t in MsgType}


# --- reading the document --------------------------------------------------------------


def fenced(start: int) -> tuple[list[str], int]:
    """The lines inside the fence opened on line index `start`, and the closing line's index."""
    end = start + 1
    while end < len(LINES) and LINES[end].strip() != "```":
        end += 1
    assert end < len(LINES), f"SPEC.md line {start + 1}: {LINES[start].strip()} block is never closed"
    return LINES[start + 1:end], end


def hex_blocks() -> list[tuple[int, str, bytes]]:
    """(line number, the naming line, the bytes) of every ```hex block, in order."""
    out, i = [], 0
    while i < len(LINES):
        if LINES[i].strip() == "```hex":
            j = i - 1
            while j >= 0 and not LINES[j].strip():
                j -= 1
            title = LINES[j] if j >= 0 else ""
            body, end = fenced(i)
            text = "".join(body)
            try:
                data = bytes.fromhex(text)
            except ValueError as e:
                raise AssertionError(f"SPEC.md line {i + 1}: not hex ({e})") from None
            out.append((i + 1, title, data))
            i = end
        i += 1
    return out


def named_type(title: str, line: int) -> MsgType:
    words = [w for w in re.findall(r"\b[A-Z][A-Z_]*[A-Z]\b", title) if w in NAMES]
    assert words, f"SPEC.md line {line}: the line before a ```hex block must name the message: {title!r}"
    return MsgType[words[0]]


def table(marker: str) -> list[list[str]]:
    """The body rows of the Markdown table right after `<!-- spec-table: MARKER -->`."""
    tag = f"<!-- spec-table: {marker} -->"
    starts = [i for i, line in enumerate(LINES) if line.strip() == tag]
    assert len(starts) == 1, f"SPEC.md must contain the marker {tag!r} exactly once (found {len(starts)})"
    i = starts[0] + 1
    while i < len(LINES) and not LINES[i].strip():
        i += 1
    rows = []
    while i < len(LINES) and LINES[i].strip().startswith("|"):
        cells = [c.strip() for c in LINES[i].strip().strip("|").split("|")]
        rows.append(cells)
        i += 1
    assert len(rows) >= 3, f"no table after {tag!r}"
    assert set("".join(rows[1])) <= set("-: "), f"the table after {tag!r} has no header rule"
    return rows[2:]


def code(cell: str) -> str:
    """The text of the first `code span` of a cell."""
    m = re.search(r"`([^`]+)`", cell)
    assert m, f"expected a `code` span in the table cell {cell!r}"
    return m.group(1)


# --- the byte examples ------------------------------------------------------------------

BLOCKS = hex_blocks()


def test_the_spec_has_the_required_examples():
    named = [named_type(title, line) for line, title, _ in BLOCKS]
    for t in (MsgType.SERVER_HELLO, MsgType.HELLO, MsgType.WELCOME, MsgType.STATE, MsgType.CONTROL):
        assert t in named, f"SPEC.md §9 lacks a {t.name} example"
    assert named.count(MsgType.HELLO) >= 2, "SPEC.md §9 needs a HELLO without and one with auth"


@pytest.mark.parametrize("line,title,data", BLOCKS, ids=[f"line{b[0]}" for b in BLOCKS])
def test_hex_example_decodes_and_reencodes_to_the_same_bytes(line, title, data):
    buf = FrameBuffer()
    buf.feed(data)
    payload = buf.next_frame()
    assert payload is not None, f"SPEC.md line {line}: not a complete frame"
    assert buf.pending == 0, f"SPEC.md line {line}: {buf.pending} bytes after the frame"
    m = decode(payload)
    assert m.type is named_type(title, line), f"SPEC.md line {line}: decodes to {m.type.name}: {title!r}"
    assert frame(encode(m)) == data, f"SPEC.md line {line}: re-encoding gives other bytes"


BREAKDOWN_ROW = re.compile(r"^([0-9a-f]{4}) {4}((?:[0-9a-f]{2} )*[0-9a-f]{2})( …)? {2,}(\S.*)$")


def breakdown_after(line: int) -> list[tuple[int, bytes, bool, str]]:
    """Rows (offset, bytes shown, shortened?, meaning) of the ```text block after the
    ```hex block that opens on SPEC.md line `line`."""
    _, end = fenced(line - 1)
    j = end + 1
    while j < len(LINES) and not LINES[j].strip():
        j += 1
    assert j < len(LINES) and LINES[j].strip() == "```text", \
        f"SPEC.md line {line}: a ```hex block must be followed by its ```text breakdown"
    body, _ = fenced(j)
    rows = []
    for text in body[1:]:  # the first line is the column header
        m = BREAKDOWN_ROW.match(text)
        assert m, f"SPEC.md near line {j + 1}: not a breakdown row: {text!r}"
        rows.append((int(m.group(1), 16), bytes.fromhex(m.group(2)), bool(m.group(3)), m.group(4)))
    return rows


@pytest.mark.parametrize("line,title,data", BLOCKS, ids=[f"line{b[0]}" for b in BLOCKS])
def test_breakdown_agrees_with_the_hex(line, title, data):
    rows = breakdown_after(line)
    assert rows and rows[0][0] == 0, f"SPEC.md line {line}: the breakdown must start at offset 0000"
    offsets = [r[0] for r in rows]
    assert offsets == sorted(set(offsets)), f"SPEC.md line {line}: breakdown offsets must increase"
    for (off, shown, shortened, meaning), nxt in zip(rows, offsets[1:] + [len(data)]):
        assert data[off:off + len(shown)] == shown, f"SPEC.md line {line}: offset {off:04x} shows other bytes"
        assert (off + len(shown) < nxt) == shortened, \
            f"SPEC.md line {line}: offset {off:04x} must show all its bytes, or end with …"
        if (m := re.search(r"float64 (\S+)", meaning)):
            assert struct.unpack(">d", data[off + 1:off + 9])[0] == float(m.group(1)), \
                f"SPEC.md line {line}: offset {off:04x} is not {m.group(1)}"
    n = struct.unpack(">I", data[:4])[0]
    assert f"payload is {n} bytes" in rows[0][3]


def test_the_auth_example_is_the_hmac_of_the_named_token_over_the_example_nonce():
    nonce = None
    checked = 0
    for line, title, data in BLOCKS:
        m = decode(data[4:])
        if isinstance(m, ServerHello):
            nonce = m.nonce
        token = re.search(r'token "([^"]*)"', title)
        if isinstance(m, Hello) and token:
            assert nonce is not None, f"SPEC.md line {line}: an auth example before any SERVER_HELLO"
            assert m.auth == auth_tag(token.group(1).encode("utf-8"), nonce), f"SPEC.md line {line}"
            assert m.auth.hex() in SPEC, "the HMAC value quoted in §9 must be the one in the frame"
            checked += 1
        elif isinstance(m, Hello):
            assert m.auth is None, f"SPEC.md line {line}: a HELLO with auth must name its token"
    assert checked >= 1, 'no HELLO example names its token (… token "…" …)'


def test_the_examples_use_this_protocol_version():
    assert f"`{PROTOCOL}`" in LINES[0]
    for line, _, data in BLOCKS:
        m = decode(data[4:])
        if isinstance(m, (ServerHello, Hello)):
            assert m.protocol == PROTOCOL, f"SPEC.md line {line}"


# --- the tables -------------------------------------------------------------------------


def test_type_codes_are_exactly_msgtype():
    rows = table("type-codes")
    assert {(int(r[0]), r[1]) for r in rows} == {(int(t), t.name) for t in MsgType}
    assert len(rows) == len(MsgType)


def test_error_codes_are_exactly_the_remote_error_codes():
    rows = table("error-codes")
    codes = [code(r[0]) for r in rows]
    assert len(codes) == len(set(codes))
    assert set(codes) == set(E.REMOTE_ERRORS_BY_CODE)


def test_the_reject_codes_the_server_uses_are_in_the_spec():
    documented = {code(r[0]) for r in table("reject-codes")}
    used = set()
    for path in (ROOT / "plant_server").rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        used |= set(re.findall(r'\bReject\(\s*"([^"]+)"', text))
        used |= set(re.findall(r'_refuse\(\s*\w+\s*,\s*"([^"]+)"', text))
    assert used, "found no REJECT code in plant_server/ (has the way REJECT is sent changed?)"
    assert used <= documented, f"REJECT codes used but not in SPEC.md §7.5: {sorted(used - documented)}"


def test_transition_table_is_exactly_lockstep_transitions():
    sides = {"server": Side.SERVER, "client": Side.CLIENT}
    documented = {}
    for state, sender, message, nxt in table("transitions"):
        key = (St[code(state)], sides[sender], MsgType[message])
        assert key not in documented, f"transition listed twice: {key}"
        documented[key] = St[code(nxt)]
    assert documented == TRANSITIONS


def test_state_after_welcome_by_role():
    documented = {role: St[code(state)] for role, state in table("after-welcome")}
    assert set(documented) == set(ROLES)
    assert documented == lockstep.AFTER_WELCOME


def test_every_state_is_described():
    described = set(re.findall(r"^\| `([A-Z_]+)` \|", SPEC, flags=re.M))
    assert {s.name for s in St} <= described


# One full message of every map type: every optional field set away from its default.
FULL = {
    MsgType.SERVER_HELLO: ServerHello(PROTOCOL, "p", b"n" * 16, 18),
    MsgType.HELLO: Hello(PROTOCOL, "controller", "pd", b"a" * 32, True, True, True, True, "trail"),
    MsgType.WELCOME: Welcome("s", 0.001, 0.5, 10, (Signal("x", "m"),), (ControlSignal("f", "N", -1.0, 1.0),),
                             {"m": 1.0}, "h", False, 3, 1.5, {"kp": 2.0}, "trail", 2.5),
    MsgType.REJECT: Reject("busy", "r"),
    MsgType.SWAP: Swap("lqr", 7, 3.0, "trail"),
    MsgType.SWAP_RESULT: SwapResult(True, "lqr", 7, 8, "r"),
    MsgType.ACTIVATE: Activate(8, ((7.0, 1.0),)),
    MsgType.DEACTIVATE: Deactivate(8, True),
    MsgType.BYE: Bye("finished", {"steps": 10}),
    MsgType.ERROR: Error("malformed", "m"),
    MsgType.NOTICE: Notice(3, "pd"),
}

_LITERALS = {"nil": None, "true": True, "false": False, '""': "", "{}": {}, "[]": []}


def _literal(text: str):
    if text in _LITERALS:
        return _LITERALS[text]
    return int(text) if re.fullmatch(r"-?\d+", text) else float(text)


def _plain(v):
    """Tuples as lists, so that a decoded () compares equal to a documented []."""
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return v


def test_every_map_message_has_a_field_table():
    assert set(FULL) == {t for t in MsgType if t not in (MsgType.STATE, MsgType.CONTROL)}


@pytest.mark.parametrize("mtype", list(FULL), ids=lambda t: t.name)
def test_field_table_matches_the_codec(mtype):
    rows = table(f"fields {mtype.name}")
    full = FULL[mtype]
    wire = msgpack.unpackb(encode(full), raw=False)[1]
    keys = [code(r[0]) for r in rows]
    assert len(keys) == len(set(keys)), f"{mtype.name}: a key is listed twice"
    assert keys == list(wire), f"{mtype.name}: SPEC.md lists {keys}, the codec sends {list(wire)} (in that order)"
    for r in rows:
        key, req, default = code(r[0]), r[2], r[3]
        assert req in ("required", "optional"), f"{mtype.name}.{key}: Req. must be required or optional"
        without = {k: v for k, v in wire.items() if k != key}
        payload = msgpack.packb([int(mtype), without], use_bin_type=True)
        if req == "required":
            with pytest.raises(E.MalformedMessage):
                decode(payload)
        else:
            got = getattr(decode(payload), key)
            assert _plain(got) == _literal(code(default)), \
                f"{mtype.name}.{key}: SPEC.md says the default is {default}, the codec uses {got!r}"


def test_token_whitespace_is_the_ascii_set_of_section_6_1():
    from protocol.auth import TOKEN_WHITESPACE, strip_token
    listed = re.search(r"Surrounding ASCII whitespace \(([^)]*)bytes\s+([0-9a-f, ]+)\)", SPEC)
    assert listed, "SPEC.md §6.1 names the bytes it strips"
    assert {int(b, 16) for b in listed.group(2).replace(",", " ").split()} == set(map(ord, TOKEN_WHITESPACE))
    assert strip_token("\t secret \r\n") == "secret"
    assert strip_token("\u00a0secret\u2003") == "\u00a0secret\u2003"  # not ASCII: part of the token
