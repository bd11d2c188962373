"""Zenoh's own TLS and mutual TLS under the transport (issue 24, What to build 2): the config
files of docs/zenoh.md, certificates made here with `cryptography`'s x509 builder, loopback."""
import datetime
import ipaddress
import threading

import pytest

import protocol.errors as E
from protocol.transports import connect, listen
from protocol.transports.zenoh.config import free_port
from tests.protocol.transports.zenoh_kit import BASE

pytestmark = pytest.mark.processes  # Zenoh sessions and sockets

x509 = pytest.importorskip("cryptography.x509")
from cryptography.hazmat.primitives import hashes, serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec  # noqa: E402
from cryptography.x509.oid import NameOID  # noqa: E402


def _name(cn: str):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _certificates(folder):
    """A CA and two leaf certificates it signed (plant, controller), valid for 127.0.0.1."""
    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_name("pantocosim test CA")).issuer_name(_name("pantocosim test CA"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(hours=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    (folder / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    paths = {"ca": folder / "ca.pem"}
    for who in ("plant", "controller"):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(_name(who)).issuer_name(ca.subject).public_key(key.public_key())
                .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
                .not_valid_after(now + datetime.timedelta(hours=1))
                .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                            x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                               critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .sign(ca_key, hashes.SHA256()))
        (folder / f"{who}.key").write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                                              serialization.PrivateFormat.PKCS8,
                                                              serialization.NoEncryption()))
        (folder / f"{who}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        paths[who] = (folder / f"{who}.key", folder / f"{who}.pem")
    return paths




def test_mutual_tls_carries_a_connection_and_refuses_a_client_without_a_certificate(tmp_path):
    c = _certificates(tmp_path)
    port = free_port("127.0.0.1")
    plant = tmp_path / "plant.json5"
    plant.write_text(f'{{ {BASE}, listen: {{ endpoints: ["tls/127.0.0.1:{port}"] }}, transport: {{ link: {{ tls: {{ '
                     f'root_ca_certificate: "{c["ca"]}", listen_private_key: "{c["plant"][0]}", '
                     f'listen_certificate: "{c["plant"][1]}", enable_mtls: true }} }} }} }}')
    ctl = tmp_path / "ctl.json5"
    ctl.write_text(f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tls/127.0.0.1:{port}"] }}, '
                   f'transport: {{ link: {{ tls: {{ root_ca_certificate: "{c["ca"]}", '
                   f'connect_private_key: "{c["controller"][0]}", connect_certificate: "{c["controller"][1]}", '
                   'enable_mtls: true } } } }')
    stranger = tmp_path / "stranger.json5"  # trusts the plant's CA but has no certificate of its own
    stranger.write_text(f'{{ {BASE}, listen: {{ endpoints: [] }}, connect: {{ endpoints: ["tls/127.0.0.1:{port}"] }}, '
                        f'transport: {{ link: {{ tls: {{ root_ca_certificate: "{c["ca"]}" }} }} }} }}')
    lst = listen(f"zenoh://127.0.0.1:{port}", zenoh_config=plant)
    try:
        assert lst.locators == [f"tls/127.0.0.1:{port}"] and lst.connects == []
        with pytest.raises(E.ConnectError, match="no zenoh link came up"):
            connect(lst.address, 1.5, zenoh_config=stranger)
        box: dict = {}
        t = threading.Thread(target=lambda: box.setdefault("s", lst.accept(10.0)))
        t.start()
        client = connect(lst.address, 10.0, zenoh_config=ctl)
        t.join(10.0)
        client.send(b"over mutual TLS")
        assert box["s"].recv(5.0) == b"over mutual TLS"
        box["s"].send(b"t" * 100_000)  # in pieces, as over TCP
        assert client.recv(5.0) == b"t" * 100_000
        client.close()
        box["s"].close()
    finally:
        lst.close()
