"""Documentation that is executed: every shell block of README.md and docs/*.md, and every
example's usage line, runs here as a user would type it (doc_run.py), or carries a marker that
says why it cannot run here or what the test changes (doc_blocks.py describes the markers). A
page or block added without either is run as it stands; a block that hides commands in another
language, a marker that matches nothing, or a fence without a language fails. The blocks whose
plant is paced to the wall clock (`--realtime`) run side by side, PACED_AT_ONCE at a time:
each mostly waits, so their waits overlap instead of adding up."""
from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import pytest

from tests.docs.doc_blocks import (SHELL, Block, MarkerError, example_blocks, looks_like_commands, markdown_blocks,
                        parse_marker, steps, unused_texts)
from tests.docs.doc_run import ROOT, BlockFailed, repository_copy, run_block

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
EXAMPLES = sorted((ROOT / "examples").rglob("*.py"))

# The examples' markers live here (a docstring is what `help()` shows: it stays as a user reads it).
EXAMPLE_MARKERS = {
    "examples/mass_spring.py": 'terminals; capture PORT "tcp://127\\.0\\.0\\.1:(\\d+)"',
    "examples/two_mass_springs.py": 'terminals; capture PORT "tcp://127\\.0\\.0\\.1:(\\d+)"',
    "examples/my_controller.py": 'setup "plant-server serve scenarios/pd.toml --endpoint tcp://127.0.0.1:7447 '
                                 '--no-plots &"; why the page has it connect to a plant it starts elsewhere',
    "examples/simulink_like_client.py": 'terminals; why the describe line is typed while the plant waits',
}


STRAY_MARKERS: list[str] = []  # reported by a test, not at collection (which would hide every other test)


def all_blocks() -> list[Block]:
    blocks = [b for page in PAGES for b in markdown_blocks(page, ROOT, STRAY_MARKERS)]
    for example in EXAMPLES:
        for b in example_blocks(example, ROOT):
            blocks.append(Block(b.source, b.line, b.lang, b.text, EXAMPLE_MARKERS.get(b.source)))
    return blocks


SHELL_BLOCKS = [b for b in all_blocks() if b.lang in SHELL]


def test_every_page_and_example_is_covered():
    """The pages are globbed (a new page is in), and the examples' usage lines found: a page
    without any shell block is fine, a shell block nobody runs is not possible."""
    sources = {b.source for b in SHELL_BLOCKS}
    assert "README.md" in sources and sum(s.startswith("docs/") for s in sources) >= 10
    for example in EXAMPLES:
        rel = str(example.relative_to(ROOT))
        assert rel in sources, f"{rel}: its docstring has no usage line (an indented command) to run"
    assert set(EXAMPLE_MARKERS) <= sources, "a marker for an example that has no usage line"


def test_every_block_says_its_language_and_no_commands_hide_outside_shell_blocks():
    bad = [f"{b.where}: a ``` block without a language (bash, text, toml, python, …)"
           for b in all_blocks() if not b.lang]
    bad += [f"{b.where}: ```{b.lang} holds commands: make it ```bash (and run it, or mark why not)"
            for b in all_blocks() if looks_like_commands(b)]
    assert bad == [], "\n".join(bad)


def test_markers_are_read_and_match_their_blocks():
    bad = list(dict.fromkeys(STRAY_MARKERS))
    for b in SHELL_BLOCKS:
        try:
            plan = parse_marker(b.marker, b.where)
        except MarkerError as e:
            bad.append(str(e))
            continue
        bad += [f"{b.where}: the marker names {t!r}, which no command of the block contains"
                for t in unused_texts(b, plan)]
        if not plan.skip and not [s for s in steps(b, plan) if s.skip is None]:
            bad.append(f"{b.where}: every command is skipped: say `skip REASON` for the block")
    for b in all_blocks():
        if b.marker and b.lang not in SHELL:
            bad.append(f"{b.where}: a doc-test marker on a ```{b.lang} block (only shell blocks run)")
    assert bad == [], "\n".join(bad)


LATER_LINES = ("plant-server swap", "plant-server watch", "--standby", "--shadow", "--takeover")


def unpaced_serves(blocks: list[Block]) -> list[str]:
    """A served run that later lines act on (a swap, a watch, a standby) must be paced: unpaced,
    a 60 s run is over in seconds on a fast machine, before the next line is typed. The run
    test cannot see that on a loaded machine (where it is slow enough), so it is a rule."""
    bad = []
    for b in blocks:
        cmds = b.commands()
        for i, (line, cmd) in enumerate(cmds):
            later = [c for _, c in cmds[i + 1:] if any(w in c for w in LATER_LINES)]
            if cmd.startswith("plant-server serve") and later and "--realtime" not in cmd:
                bad.append(f"{b.source}:{line}: `{cmd}` is acted on by `{later[0]}`: add --realtime 1 (and say why)")
    return bad


def test_a_served_run_that_later_lines_act_on_is_paced(tmp_path):
    assert unpaced_serves(SHELL_BLOCKS) == []
    before, = page(tmp_path, "```bash\nplant-server serve s.toml --endpoint tcp://127.0.0.1:7447\n"
                             "plant-server swap --endpoint tcp://127.0.0.1:7447 --to passive\n```\n")
    assert unpaced_serves([before]) == ["page.md:2: `plant-server serve s.toml --endpoint tcp://127.0.0.1:7447` "
                                        "is acted on by `plant-server swap --endpoint tcp://127.0.0.1:7447 "
                                        "--to passive`: add --realtime 1 (and say why)"]


def is_paced(block: Block) -> bool:
    """A block whose plant is paced to the wall clock: its test mostly waits."""
    return any("--realtime" in cmd for _, cmd in block.commands())


PACED = [b for b in SHELL_BLOCKS if is_paced(b) and not parse_marker(b.marker, b.where).skip]
UNPACED = [b for b in SHELL_BLOCKS if b not in PACED]
PACED_AT_ONCE = 3  # paced blocks run side by side (each a plant and its controllers, mostly waiting)


def worst_case(block: Block) -> float:
    """The longest a block may take without failing: each command's deadline, twice (its run
    and its end), and its setup's."""
    plan = parse_marker(block.marker, block.where)
    return (2 * len(steps(block, plan)) + len(plan.setup)) * plan.timeout


def run_in_a_copy(block: Block, where: Path) -> None:
    copy = repository_copy(where / "repo")
    run_block(block, parse_marker(block.marker, block.where), copy)
    shutil.rmtree(copy)  # a few MB a block; a failing block's copy stays for a look


@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.parametrize("block", UNPACED, ids=[b.where for b in UNPACED])
def test_the_documented_commands_work(block, tmp_path):
    plan = parse_marker(block.marker, block.where)
    if plan.skip:
        pytest.skip(f"{block.where}: {plan.skip}")
    run_in_a_copy(block, tmp_path)


@pytest.fixture(scope="module")
def paced_blocks(request, tmp_path_factory):
    """The paced blocks whose tests were selected, started together, PACED_AT_ONCE at a time,
    each in its own copy of the repository on its own free ports: a paced run waits on the
    wall clock, so their waits overlap instead of adding up. Block -> (its thread, what it
    raised or None). At the end every thread is joined (after -x too: no process left)."""
    slots, outcome = threading.Semaphore(PACED_AT_ONCE), {}
    selected = {item.callspec.params["block"].where for item in request.session.items
                if item.originalname == "test_the_paced_documented_commands_work"}

    def run(block: Block) -> None:
        with slots:
            try:
                run_in_a_copy(block, tmp_path_factory.mktemp("paced"))
                outcome[block.where] = None
            except BaseException as exc:  # handed to the block's own test
                outcome[block.where] = exc
    threads = {b.where: threading.Thread(target=run, args=(b,), name=b.where, daemon=True)
               for b in PACED if b.where in selected}
    for t in threads.values():
        t.start()
    yield threads, outcome
    for t in threads.values():
        t.join(sum(worst_case(b) for b in PACED))


@pytest.mark.slow
@pytest.mark.processes
@pytest.mark.parametrize("block", PACED, ids=[b.where for b in PACED])
def test_the_paced_documented_commands_work(block, paced_blocks):
    """As test_the_documented_commands_work, for the blocks paced to the wall clock (run side by
    side by the fixture). The wait: every paced block's deadlines one after the other (a hang
    guard; run_block holds each command to its own deadline)."""
    threads, outcome = paced_blocks
    deadline = sum(worst_case(b) for b in PACED)
    threads[block.where].join(deadline)
    assert not threads[block.where].is_alive(), f"{block.where}: still running after {deadline:g} s"
    if outcome[block.where] is not None:
        raise outcome[block.where]


# --- the harness can fail, and says where -----------------------------------------------------

def page(tmp_path: Path, text: str) -> list[Block]:
    p = tmp_path / "page.md"
    p.write_text(text)
    return markdown_blocks(p, tmp_path)


@pytest.mark.processes
def test_a_failing_command_is_named_with_its_file_and_line(tmp_path):
    b, = page(tmp_path, "# t\n\n```bash\ntrue\nplant-server run no/such.toml --set run.duration=1\n```\n")
    with pytest.raises(BlockFailed) as e:
        run_block(b, parse_marker(None, b.where), tmp_path)
    assert "page.md:5: `plant-server run no/such.toml --set run.duration=1` exited 2 (expected 0)" in str(e.value)


@pytest.mark.processes
def test_a_terminal_that_never_ends_fails_at_its_deadline(tmp_path):
    b, = page(tmp_path, '<!-- doc-test: terminals; timeout 2 -->\n```bash\necho up; sleep 600\necho two\n```\n')
    with pytest.raises(BlockFailed, match=r"page.md:3: `echo up; sleep 600` was still running 2 s after"):
        run_block(b, parse_marker(b.marker, b.where), tmp_path)


@pytest.mark.processes
def test_terminals_start_in_order_and_adaptations_are_applied(tmp_path):
    b, = page(tmp_path, '<!-- doc-test: terminals; replace "sleep 60" "sleep 0.2"; append "echo got" "+"; '
                        'capture P "port 127.0.0.1:(\\d+)"; exit 3 "exit 3" -->\n'
                        "```bash\necho port 127.0.0.1:7447; sleep 60  # first\necho got P\nbash -c 'exit 3'\n```\n")
    procs = run_block(b, parse_marker(b.marker, b.where), tmp_path)
    first, second, _ = procs
    written = first.lines[0].rpartition(":")[2]
    assert written != "7447" and written.isdigit()  # a free port, the same in every command
    assert second.lines == [f"got {written} +"]
    assert [p.popen.returncode for p in procs] == [0, 0, 3]


@pytest.mark.processes
def test_lines_typed_into_one_terminal_share_its_shell(tmp_path):
    b, = page(tmp_path, "```bash\nexport DOC_TEST_X=1 && mkdir -p sub && cd sub\n"
                        "test \"$DOC_TEST_X\" = 1 && test \"$(basename \"$PWD\")\" = sub\n```\n")
    procs = run_block(b, parse_marker(None, b.where), tmp_path)
    assert [p.popen.returncode for p in procs] == [0, 0]


@pytest.mark.parametrize("marker, error", [("skip", "needs a reason"), ("frobnicate x", "unknown doc-test"),
                                           ("replace a", "takes 2 argument"), ('why "open', "No closing")])
def test_a_bad_marker_is_refused_with_its_place(tmp_path, marker, error):
    b, = page(tmp_path, f"text\n<!-- doc-test: {marker} -->\n```bash\ntrue\n```\n")
    with pytest.raises(MarkerError, match=error):
        parse_marker(b.marker, b.where)


def test_a_marker_away_from_a_block_and_hidden_commands_are_found(tmp_path):
    with pytest.raises(MarkerError, match="page.md:1: a doc-test marker must be"):
        page(tmp_path, "<!-- doc-test: skip because -->\n\ntext\n```bash\ntrue\n```\n")
    hidden, = page(tmp_path, "```text\nplant-server run x.toml\n```\n")
    assert looks_like_commands(hidden)


@pytest.mark.slow
@pytest.mark.processes  # the trace writer is a process
def test_the_annotated_scenario_runs(tmp_path):
    """docs/scenarios.md's annotated scenario is a scenario: it runs, its swap included."""
    from plant_server.config.scenario import load_scenario
    from plant_server.launch import run_scenario
    toml = next(b for b in markdown_blocks(ROOT / "docs" / "scenarios.md", ROOT) if b.lang == "toml")
    path = tmp_path / "annotated.toml"
    path.write_text(toml.text)
    sc = load_scenario(path, ["run.duration=10.5", 'transport.kind="memory"'])
    res = run_scenario(sc, out_dir=tmp_path / "out", transport="memory", pin=False, plots=False)
    assert res.ok, res.error
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [s["name"] for s in summary["segments"]] == [sc.controller.name, sc.swaps[0].to]
