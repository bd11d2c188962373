"""The wire recording's binary records (results/wire_records.py) come back as they went in."""
from plant_server.results.wire_records import DIRECTIONS, records, take, tap_into


def test_every_direction_step_and_payload_comes_back():
    buf = bytearray()
    tap, other = tap_into(buf, "controller 'pd'"), tap_into(buf, "ünïcode")
    sent = [("tx", b"\x94\x05\x00", 0), ("rx", b"", None), ("raw-tx", b"\x00" * 8, 7), ("raw-rx", b"x", 2 ** 40)]
    for d, p, k in sent:
        tap(d, p, k)
    other("rx", b"abc", 3)
    got = list(records(take(buf)))
    assert not buf and [r[1:] for r in got] == [[d, "controller 'pd'", k, p] for d, p, k in sent] + \
        [["rx", "ünïcode", 3, b"abc"]]
    assert all(isinstance(r[0], float) for r in got) and set(DIRECTIONS) == {d for d, _, _ in sent}
