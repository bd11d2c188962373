"""The docs stay true to the tree: the README opens with the two set-up commands and stays
short, every relative Markdown link resolves, docs/README.md indexes every page, and nothing
in the repository refers to documents that live outside it."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_LINES = 160  # "at most ~150": the README is a tour, the rest lives in docs/

SETUP = ("python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' "
         "&& plant-server run scenarios/quickstart.toml")
TESTS = ". .venv/bin/activate && python -m pytest -q"

# Split so that this file does not cite them itself.
OUTSIDE = ("../" + "shared", "/work/" + "shared", "DESIGN" + ".md")


def markdown_files() -> list[Path]:
    return [README, ROOT / "protocol" / "SPEC.md", *sorted(DOCS.rglob("*.md"))]


# --- links ---------------------------------------------------------------------------------

FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)", re.M)


def links(text: str) -> list[str]:
    """Targets of inline links, images and reference definitions, outside code."""
    text = INLINE_CODE.sub("", FENCE.sub("", text))
    return LINK.findall(text) + REFERENCE.findall(text)


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    bad = []
    for target in links(path.read_text(encoding="utf-8")):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue  # a URL (https:, mailto:) or an anchor in the same page
        file_part = target.split("#", 1)[0]
        if not (path.parent / file_part).exists():
            bad.append(f"{path.relative_to(root)}: {target}")
    return bad


def test_every_relative_link_resolves():
    bad = [b for p in markdown_files() for b in broken_links(p)]
    assert bad == [], "links to files that do not exist:\n" + "\n".join(bad)


def test_the_link_check_can_fail(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[ok](page.md) [gone](missing.md#x) ![img](img/none.png) [web](https://example.org)\n"
                    "`[code](not-a-link.md)`\n```\n[fenced](also-not.md)\n```\n[ref]: ./nope.md\n")
    (tmp_path / "img").mkdir()
    assert broken_links(page, tmp_path) == ["page.md: missing.md#x", "page.md: img/none.png", "page.md: ./nope.md"]


# --- the README ------------------------------------------------------------------------------

def test_readme_opens_with_the_two_setup_commands():
    text = README.read_text(encoding="utf-8")
    first_block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert first_block and text.index("```bash") < text.index("\n## "), "the set-up commands come first"
    assert first_block.group(1).splitlines() == [SETUP, TESTS]
    assert (ROOT / "scenarios" / "quickstart.toml").is_file()


def test_ci_runs_the_readmes_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    test_command = TESTS.split(" && ", 1)[1]
    assert test_command in ci, f".ci/run must run {test_command!r}, as the README says"


def test_readme_stays_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines; move detail to docs/ (limit {README_MAX_LINES})"


def test_code_shown_from_examples_is_the_examples_code():
    """A ```python block that starts with `# examples/FILE.py` shows that file's code, verbatim."""
    shown = 0
    for page in markdown_files():
        for block in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            first, _, body = block.partition("\n")
            m = re.match(r"# (examples/[\w./-]+\.py)", first)
            if m:
                shown += 1
                assert body.strip() in (ROOT / m.group(1)).read_text(), f"{page.name}: {m.group(1)} differs"
    assert shown >= 2  # the README's and library-api.md's Skyhook


# --- the index -------------------------------------------------------------------------------

def test_docs_index_lists_every_page():
    index = DOCS / "README.md"
    listed = {(index.parent / t.split("#", 1)[0]).resolve() for t in links(index.read_text(encoding="utf-8"))}
    pages = {p.resolve() for p in DOCS.glob("*.md") if p != index}
    missing = sorted(p.name for p in pages - listed)
    assert missing == [], f"docs/README.md does not list: {', '.join(missing)}"


# --- nothing cites documents outside the repository ------------------------------------------

def tracked_files() -> list[Path]:
    if shutil.which("git") and (ROOT / ".git").exists():
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
        return [ROOT / name for name in out.decode().split("\0") if name]
    skip = {".git", ".venv", "results", "__pycache__"}  # a source tree without git
    return [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]


def citations_outside(paths, root: Path = ROOT) -> list[str]:
    found = []
    for path in paths:
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError, IsADirectoryError):
            continue  # binary (figures), or deleted but not yet committed
        for no, line in enumerate(text.splitlines(), 1):
            if any(s in line for s in OUTSIDE):
                found.append(f"{path.relative_to(root)}:{no}: {line.strip()}")
    return found


@pytest.mark.processes  # git ls-files
def test_no_file_cites_documents_outside_the_repository():
    found = citations_outside(tracked_files())
    assert found == [], ("the project's documents must be in the project (copy what is needed "
                         "into docs/ or the data files, with its source):\n" + "\n".join(found))


@pytest.mark.parametrize("line", ["see ../" + "shared/DESIGN" + ".md §5", "# values as in /work/" + "shared/data/x.toml",
                                  "the contract (DESIGN" + ".md)"])
def test_the_citation_check_can_fail(tmp_path, line):
    f = tmp_path / "probe.py"
    f.write_text(f"fine\n{line}\n")
    (tmp_path / "figure.png").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    assert citations_outside([f, tmp_path / "figure.png"], tmp_path) == [f"probe.py:2: {line}"]
