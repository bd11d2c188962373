"""Item 13: a token file others can read is warned about; one that is not UTF-8 text is a clear error.
Real processes: the plant (`serve`) and a controller read the file named by PANTOCOSIM_TOKEN_FILE."""
import os
import subprocess
import sys

import pytest

from tests.kit import ROOT
from protocol.transports.token import load_token

pytestmark = pytest.mark.processes

PASSIVE = ROOT / "scenarios" / "ci" / "passive.toml"


def serve(tmp_path, token_file, timeout=120):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PANTOCOSIM_TOKEN")}
    env["PANTOCOSIM_TOKEN_FILE"] = str(token_file)
    return subprocess.run([sys.executable, "-m", "plant_server", "serve", str(PASSIVE), "--endpoint",
                           "tcp://127.0.0.1:0", "--out", str(tmp_path / "out"), "--no-plots", "--quiet",
                           "--set", "run.connect_timeout=0.5"],
                          capture_output=True, text=True, timeout=timeout, env=env)


def test_a_group_or_world_readable_token_file_is_warned_about(tmp_path):
    f = tmp_path / "token"
    f.write_text("s3cret\n")
    for mode in (0o640, 0o604):
        os.chmod(f, mode)
        r = serve(tmp_path, f)
        assert "readable by" in r.stderr and str(f) in r.stderr and "chmod 600" in r.stderr, r.stderr
    os.chmod(f, 0o600)
    r = serve(tmp_path, f)
    assert "readable by" not in r.stderr, r.stderr
    assert "no controller connected" in r.stderr  # the token itself was fine: the run waited


def test_a_token_file_that_is_not_utf8_is_a_clear_error(tmp_path):
    f = tmp_path / "token"
    f.write_bytes(b"\xff\xfe\x00secret")
    os.chmod(f, 0o600)
    r = serve(tmp_path, f)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert f"PANTOCOSIM_TOKEN_FILE={f}" in r.stderr and "UTF-8" in r.stderr, r.stderr


def test_only_ascii_whitespace_is_stripped_from_a_token(tmp_path):
    """SPEC.md §6.1: what a client in any language strips; a no-break space is part of the token."""
    f = tmp_path / "token"
    f.write_text("\n  s3cret \t\r\n", encoding="utf-8")
    f.chmod(0o600)
    assert load_token({"PANTOCOSIM_TOKEN_FILE": str(f)}, warn=lambda text: None) == b"s3cret"
    assert load_token({"PANTOCOSIM_TOKEN": "\u00a0s3cret\u2003"}) == "\u00a0s3cret\u2003".encode()
