"""The command line as users run it: real processes, real TCP, real files."""
import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.kit import ROOT, wait_for_rows
from plant_server.plant_run import SUMMARY_KEYS

pytestmark = pytest.mark.processes

QUICK = str(ROOT / "scenarios" / "quickstart.toml")
PD = str(ROOT / "scenarios" / "pd.toml")
SHORT = ["--set", "run.duration=2.5", "--no-plots"]


def summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def test_run_over_tcp_equals_memory_bit_for_bit(run_cli, tmp_path):
    tcp = run_cli("plant_server", "run", QUICK, "--out", "tcp", *SHORT)
    assert tcp.returncode == 0, tcp.stderr
    mem = run_cli("plant_server", "run", QUICK, "--out", "mem", "--transport", "memory", *SHORT)
    assert mem.returncode == 0, mem.stderr
    s_tcp, s_mem = summary(tmp_path / "tcp"), summary(tmp_path / "mem")
    assert s_tcp["transport"] == "tcp" and s_mem["transport"] == "memory"
    assert s_tcp["trace_sha256"] == s_mem["trace_sha256"]
    assert s_tcp["steps"] == 2500 and s_tcp["complete"] is True
    assert set(SUMMARY_KEYS) <= set(s_tcp) and s_tcp["scenario_hash"] and s_tcp["error"] is None  # + analysis
    for key in ("mean", "std", "max", "min", "stat_max", "stat_min", "loss_pct"):
        assert isinstance(s_tcp["contact_force"][key], float)
    assert "contact force: mean" in tcp.stdout
    for name in ("trace.csv", "events.jsonl", "run.json", "controller-passive.log", "recording.msgpack"):
        assert (tmp_path / "tcp" / name).is_file()


def test_a_rerun_into_the_same_folder_leaves_nothing_of_the_old_run(run_cli, tmp_path):
    out = tmp_path / "again"
    out.mkdir()
    (out / "shadow.csv").write_text("k,controller,u_force\n0,old,1.0\n")  # a shadow of an earlier run
    (out / "run.json").write_text('{"n_steps": 1, "dt": 0.001, "measurements": [], "controls": []}')  # its run.json
    r = run_cli("plant_server", "run", QUICK, "--out", str(out), *SHORT)
    assert r.returncode == 0, r.stderr
    assert not (out / "shadow.csv").exists() and "shadow.csv" not in r.stdout
    assert "(trace.csv, summary.json, events.jsonl, recording.msgpack)" in r.stdout  # --no-plots: no plots/


def test_pd_control_changes_the_contact_force(run_cli, tmp_path):
    a = run_cli("plant_server", "run", QUICK, "--out", "passive", *SHORT)
    b = run_cli("plant_server", "run", PD, "--out", "pd", *SHORT)
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    std_p, std_c = summary(tmp_path / "passive")["contact_force"]["std"], summary(tmp_path / "pd")["contact_force"]["std"]
    assert abs(std_c - std_p) > 0.05 * std_p, (std_p, std_c)


def test_serve_and_controller_client_in_two_terminals(tmp_path):
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", QUICK, "--endpoint",
                              "tcp://127.0.0.1:0", "--out", str(tmp_path / "srv"), *SHORT, "--quiet"],
                             stderr=subprocess.PIPE, text=True)
    line = serve.stderr.readline()
    assert "listening on tcp://127.0.0.1:" in line, line
    endpoint = line.split("listening on ")[1].split()[0]
    client = subprocess.run([sys.executable, "-m", "controller_client", "pd", "--endpoint", endpoint,
                             "--set", "kp=1500"], capture_output=True, text=True, timeout=60)
    assert client.returncode == 0, client.stderr
    assert "answered 2500 steps" in client.stdout
    assert serve.wait(60) == 0
    assert summary(tmp_path / "srv")["controllers"][0]["name"] == "pd"


def test_killed_controller_process_fails_the_run_fast_and_keeps_the_trace(tmp_path):
    out = tmp_path / "killed"
    serve = subprocess.Popen([sys.executable, "-m", "plant_server", "serve", QUICK, "--endpoint",
                              "tcp://127.0.0.1:0", "--out", str(out), "--set", "run.duration=600",
                              "--set", "output.flush_every=0.05", "--no-plots", "--quiet"],
                             stderr=subprocess.PIPE, text=True)
    endpoint = serve.stderr.readline().split("listening on ")[1].split()[0]
    client = subprocess.Popen([sys.executable, "-m", "controller_client", "passive", "--endpoint", endpoint])
    wait_for_rows(out / "trace.csv", 2000, timeout=30)
    client.send_signal(signal.SIGKILL)
    rc = serve.wait(60)
    err = serve.stderr.read()
    assert rc == 1
    lost = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()
            if '"controller_lost"' in line]
    # noticed at once: by the closed connection, not at the step deadline
    assert len(lost) == 1 and lost[0]["error_code"] == "closed", lost
    assert "controller 'passive' lost at step" in err and "partial results" in err
    step = int(err.split("lost at step ")[1].split()[0])
    rows = (out / "trace.csv").read_text().splitlines()
    assert int(rows[-1].split(",")[0]) == step - 1
    s = summary(out)
    assert s["complete"] is False and s["last_complete_step"] == step - 1


def test_a_broken_scenario_lists_every_problem_and_exits_2(run_cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[run]\nduraton = 1.0\ndt = "fast"\n[plant]\nspeed = 900.0\nactuator = "wing"\n[colour]\nx = 1\n')
    r = run_cli("plant_server", "run", str(bad))
    assert r.returncode == 2
    for needle in ("run.duraton: unknown key (did you mean 'duration'?)", "run.dt: expected a number",
                   "plant.speed: 900 km/h is out of range", "plant.actuator: 'wing' is not one of",
                   "colour: unknown key"):
        assert needle in r.stderr, r.stderr


def test_set_with_a_bad_value_is_a_scenario_problem(run_cli):
    r = run_cli("plant_server", "run", QUICK, "--set", "plant.speed=fast")
    assert r.returncode == 2 and "plant.speed: expected a number (km/h), got a string 'fast'" in r.stderr


def test_unknown_controller_fails_clearly(run_cli, tmp_path):
    r = run_cli("plant_server", "run", QUICK, "--set", "controller.name=nosuch", "--set", "run.connect_timeout=20")
    assert r.returncode == 2
    assert "controller.name: unknown controller 'nosuch'" in r.stderr and "registered:" in r.stderr


def test_a_controller_that_dies_before_connecting_fails_the_run_with_its_words(run_cli, tmp_path):
    bad = tmp_path / "boom.py"
    bad.write_text("class Boom:\n    def __init__(self):\n        raise RuntimeError('no gains for you')\n"
                   "    def reset(self, welcome): pass\n    def __call__(self, k, y): return [0.0]\n")
    r = run_cli("plant_server", "run", QUICK, "--set", f"controller.name={bad}:Boom")
    assert r.returncode in (1, 2) and "no gains for you" in r.stderr, r.stderr


def test_physics_checks_refuse_an_unresolvable_dt_and_a_supersonic_train(run_cli):
    r = run_cli("plant_server", "run", QUICK, "--set", "run.dt=0.01", "--set", "plant.overrides.k1=1e6")
    assert r.returncode == 2 and "cannot resolve the stiffest mode" in r.stderr, r.stderr
    r = run_cli("plant_server", "run", QUICK, "--set", 'plant.catenary="SYT 15/15"', "--set", "plant.speed=450")
    assert r.returncode == 2 and "above the wave speed" in r.stderr, r.stderr


@pytest.mark.parametrize("cmd", [("plant_server", "--help"), ("plant_server", "run", "--help"),
                                 ("controller_client", "--help")])
def test_help_teaches(run_cli, cmd):
    r = run_cli(*cmd)
    assert r.returncode == 0 and "example" in r.stdout


def test_version_says_which_step_codec_runs(run_cli):
    from protocol import step_codec
    for cmd, prog in (("plant_server", "plant-server"), ("controller_client", "controller-client")):
        r = run_cli(cmd, "--version")
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith(f"{prog} ") and "protocol pantocosim/1" in r.stdout
        assert f"step codec: {step_codec.IMPLEMENTATION}" in r.stdout


def test_a_command_imports_only_its_own_module_and_help_lists_them_all(run_cli):
    probe = ("import sys; from plant_server.cli import build_parser; build_parser(['run', 'x.toml']); "
             "print(sorted(m for m in ('plant_server.commands.calibrate', 'plant_server.commands.validate', 'plant_server.validation.thesis', 'scipy.optimize') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
    r = run_cli("plant_server", "--help")
    assert all(c in r.stdout for c in ("run", "serve", "swap", "replay", "calibrate", "study", "validate", "report"))
    r = run_cli("plant_server", "calibrate", "--help")
    assert r.returncode == 0 and "calibrate" in r.stdout


def test_public_bind_without_token_refuses_to_start(run_cli):
    r = run_cli("plant_server", "serve", QUICK, "--endpoint", "tcp://0.0.0.0:0")
    assert r.returncode == 2 and "without a token" in r.stderr and "PANTOCOSIM_TOKEN" in r.stderr


def test_run_over_zenoh_equals_tcp(run_cli, tmp_path):
    z = run_cli("plant_server", "run", QUICK, "--out", "z", "--transport", "zenoh", *SHORT)
    assert z.returncode == 0, z.stderr
    t = run_cli("plant_server", "run", QUICK, "--out", "t", *SHORT)
    assert t.returncode == 0, t.stderr
    assert summary(tmp_path / "z")["transport"] == "zenoh"
    assert summary(tmp_path / "z")["trace_sha256"] == summary(tmp_path / "t")["trace_sha256"]


def test_a_zenoh_config_that_listens_publicly_needs_a_token(run_cli, tmp_path):
    cfg = tmp_path / "public.json5"
    cfg.write_text('{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:0"] }, '
                   'scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }')
    r = run_cli("plant_server", "serve", QUICK, "--endpoint", "zenoh://127.0.0.1:0", "--zenoh-config", str(cfg))
    assert r.returncode == 2 and "from the Zenoh configuration" in r.stderr and "PANTOCOSIM_TOKEN" in r.stderr
