"""The commands in one place (plant_server/commands/, one module per command named after it,
cli.COMMANDS the one table), and a command whose module is missing is an error that says so."""
import pytest

from plant_server import cli
from tests.kit import ROOT

COMMANDS_DIR = ROOT / "plant_server" / "commands"
NOT_COMMANDS = {"__init__", "console"}  # the package, and what run, serve and report print


def test_every_command_module_is_in_the_table_and_every_entry_is_one():
    modules = {p.stem for p in COMMANDS_DIR.glob("*.py")} - NOT_COMMANDS
    assert set(cli.COMMANDS) == modules
    for name, module in cli.COMMANDS.items():
        assert module == f"plant_server.commands.{name}"
        m = cli.load_command(module)
        assert callable(m.register) and callable(m.main), module


@pytest.mark.parametrize("argv", [["run", "x.toml"], ["--help"], []])
def test_a_missing_command_module_is_an_error_not_an_absence(monkeypatch, capsys, argv):
    monkeypatch.setitem(cli.COMMANDS, "run", "plant_server.commands.no_such_command")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "plant_server.commands.no_such_command, is missing from the installation" in err
    assert "reinstall pantocosim" in err and "Traceback" not in err


def test_an_import_error_inside_a_command_is_not_taken_for_a_missing_command(monkeypatch, tmp_path):
    (tmp_path / "broken_cmd_i25.py").write_text("import no_such_dependency_i25\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.COMMANDS, "run", "broken_cmd_i25")
    with pytest.raises(ModuleNotFoundError, match="no_such_dependency_i25"):
        cli.main(["run", "x.toml"])
