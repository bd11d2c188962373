"""Zenoh transport (eclipse-zenoh 1.x): whole payloads as Zenoh samples, no framing.

Embedded by default: the plant's listener opens a Zenoh session in peer mode that listens
on tcp/HOST:PORT only (multicast and gossip scouting off); each controller opens its own
peer session that connects there and listens nowhere. A Zenoh JSON5 file
(`zenoh_config=PATH`, else $PANTOCOSIM_ZENOH_CONFIG) replaces those defaults for routers, other hosts, TLS or
user/password. docs/zenoh.md has the design, the measurements behind it and the pitfalls.

Key expressions, all under one prefix P = pantocosim/<PORT> (PORT from the endpoint;
`zenoh_prefix=` overrides it; Zenoh's own `namespace` setting isolates whole networks):

    P/accept                 queryable of the listener: a client's announce {v, cid, zid, x, t}
    P/<cid>/c2s              client -> server payloads (one sample per message)
    P/<cid>/s2c              server -> client payloads
    P/<cid>/alive/client     liveliness token of the client's connection
    P/<cid>/alive/plant      liveliness token of the server's side of that connection

<cid> is a random 64-bit id chosen by the client. The client declares its s2c
subscriber, its token and its watch on the plant token *before* it announces itself,
and repeats the announce until the listener replies; the listener declares the c2s
subscriber, the s2c publisher and its token, checks that its publisher is matched and
the client's token is alive, and only then replies. The client returns only once its own
publisher is matched and the plant's token is seen, so neither side's first message can
be published into the void.

Deadlines: recv() blocks in the subscriber's channel (no GIL held, no polling) after it
registered its deadline with the session's watchdog thread; when a deadline passes, the
watchdog publishes a session-local wake sample (empty payload, attachment b"w") into
that connection's own subscription and recv() raises PeerTimeout. A peer that dies (its
liveliness token disappears: process killed, link lost) or closes (an in-band close
sample, kind c) wakes the receiver the same way: PeerClosed, after any message
that arrived before it. Payloads above 16 KiB go as several samples (kind m on
all but the last): the low-latency Zenoh transport has no fragmentation and was measured
to drop single samples of 40 KiB and more. Every sample of a connection is sealed (AES-GCM)
with keys the announce and its reply agree (X25519 + HKDF bound to the token, keys.py): a
session that did not make the connection can neither read it nor speak in it, and a client
with a token takes only a reply that proves the token (SPEC §2.3). The listener never waits
on one announce (half-made connections are watched together) and bounds what strangers can
make it keep.

The code, by idea: config.py builds the config (defaults, file, runtime settings, the
user dictionary), session.py holds a session and its watchdog, keys.py the connection keys
and the seal, link.py one connection (pieces, deadlines, liveliness), announce.py the
announce's reply (what the listener answers, what a client accepts), listener.py the
plant's side of the handshake (ZenohListener), client.py the controller's (connect).
"""
