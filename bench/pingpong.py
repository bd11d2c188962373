"""A bare TCP ping-pong: two processes, one pinned CPU, framed payloads of given sizes.
The floor that the lockstep framework is compared with (bench/lockstep.py)."""
from __future__ import annotations

import socket
import struct
import subprocess
import sys
import time

HDR = struct.Struct(">I")


def _recv_exact(sock, n):
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise EOFError
        buf += chunk
    return bytes(buf)


def _recv_frame(sock):
    (n,) = HDR.unpack(_recv_exact(sock, 4))
    return _recv_exact(sock, n)


def echo_server(port: int, reply_size: int) -> None:
    """The child: answer each frame with a frame of reply_size bytes until EOF."""
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    reply = HDR.pack(reply_size) + b"x" * reply_size
    try:
        while True:
            _recv_frame(sock)
            sock.sendall(reply)
    except EOFError:
        pass


def pingpong(n: int, ping_size: int, pong_size: int) -> list[float]:
    """Round-trip times (s) of n framed exchanges with a child process on this CPU."""
    lst = socket.socket()
    lst.bind(("127.0.0.1", 0))
    lst.listen(1)
    port = lst.getsockname()[1]
    child = subprocess.Popen([sys.executable, __file__, "serve", str(port), str(pong_size)])
    conn, _ = lst.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    ping = HDR.pack(ping_size) + b"y" * ping_size
    times = []
    clock = time.perf_counter
    for _ in range(n):
        t = clock()
        conn.sendall(ping)
        _recv_frame(conn)
        times.append(clock() - t)
    conn.close()
    child.wait(5)
    lst.close()
    return times


if __name__ == "__main__" and sys.argv[1:2] == ["serve"]:
    echo_server(int(sys.argv[2]), int(sys.argv[3]))
