"""A controller written from protocol/SPEC.md §10 alone: a socket and a msgpack library, none
of pantocosim's code (no protocol/, no controller_client/), so that what it needs to know is
what the text says. Run as a script it is its own process:

    python tests/protocol/spec_client.py HOST PORT NAME GROUP GAIN

(GROUP "-" for none) and prints `answered N` at BYE, `rejected CODE: REASON` at REJECT."""
import math
import socket
import struct
import sys
import time

import msgpack

PROTOCOL = "pantocosim/1"
MAX = 1 << 20


def send(sock, message):
    payload = msgpack.packb(message, use_bin_type=True)
    sock.sendall(struct.pack(">I", len(payload)) + payload)


def read_exactly(sock, n, deadline):
    buf = b""
    while len(buf) < n:
        sock.settimeout(max(0.001, deadline - time.monotonic()))
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise SystemExit("plant closed the connection")
        buf += chunk
    return buf


def recv(sock, timeout):
    deadline = time.monotonic() + timeout
    n = struct.unpack(">I", read_exactly(sock, 4, deadline))[0]
    if n == 0 or n > MAX:
        raise SystemExit("bad frame length")
    return msgpack.unpackb(read_exactly(sock, n, deadline), raw=False)


def main(host, port, name, group, gain):
    sock = socket.create_connection((host, int(port)), timeout=10)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    m = recv(sock, 10)
    assert m[0] == 1 and m[1]["protocol"] == PROTOCOL
    hello = {"protocol": PROTOCOL, "role": "controller", "name": name, "auth": None,
             "standby": False, "shadow": False, "takeover": False}
    if group != "-":
        hello["group"] = group
    send(sock, [2, hello])
    m = recv(sock, 10)
    if m[0] == 4:
        print(f"rejected {m[1]['code']}: {m[1]['reason']}", flush=True)
        return
    assert m[0] == 3
    w = m[1]
    names = [s[0] for s in w["measurements"]]
    ix, n_ctrl = names.index("x"), len(w["controls"])  # the group's channels, by their plain names
    deadline = w.get("step_deadline", 5.0) + w.get("hold_wait", 0.0)
    expect, wait, answered = w.get("start_step", 0), max(deadline, 10.0), 0
    while True:
        m = recv(sock, wait)
        if m[0] == 5:
            k, y = m[1], m[2:]
            assert k == expect and len(y) == len(names) and all(math.isfinite(v) for v in y)
            send(sock, [6, k] + [float(-gain * y[ix])] * n_ctrl)
            answered, expect, wait = answered + 1, k + 1, deadline
        elif m[0] == 11:
            print(f"answered {answered} group {w.get('group')}", flush=True)
            sock.close()
            return
        else:
            raise SystemExit(f"unexpected message {m[0]}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
