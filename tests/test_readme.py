"""Every code example of README.md and of the docs/*.md pages runs as written.

The fenced blocks are read from README.md and from every ``docs/*.md`` page when
the tests are collected (never copied here): one test per block, parametrised by
page and block and named by the page and the line of its opening fence
(``README.md:139-python``, ``docs/theory.md:120-python``), so a block that breaks
fails its own test, which names that line.  Every page follows the same rules.
YAML blocks (```yaml) must load; a tune space file among them (``parameters`` and
``objectives``) must pass ``coopctl.load_space`` against configs/paper_flexible.yaml.
A fenced block in any other language fails too: a new kind of
example needs a rule here.  The one way to leave a block out is a comment on the
line just above its fence, ``<!-- not run by tests/test_readme.py: REASON -->``
(invisible on the rendered page); its test is then skipped with that reason,
which the test summary shows (today: the maintainers' upgrade of
``constraints.txt``, an unpinned install that rewrites that file).

Python blocks (```python) each run alone, in a fresh namespace of their own (not
one cumulative namespace: the pages say that each example stands alone,
imports included, so a block may not use what an earlier one defined).  They run
in this interpreter, as written, with the working directory a temporary folder
holding a ``configs`` link to the repository's ``configs/``: the examples'
``configs/...`` paths resolve as from the repository root, and the folders they
write (``runs/``, ``validation/``, ``sweeps/``) land in the temporary folder.  A
traceback points at the page's own line numbers.

Shell blocks (```sh): lines joined at a trailing backslash, ``#`` comments
dropped, each line split at ``&&`` into commands, run in order (no shell), from
such a temporary folder; each must exit 0.  Rules:

- skipped: the install commands (``python3.11 -m venv ...``, ``.venv/bin/pip
  install ...``) and the test command (``.venv/bin/pytest ...``): they are what
  CI runs to get here, and this test runs inside that pytest;
- ``.venv/bin/coopctl`` (or plain ``coopctl``) runs as the ``coopctl`` script
  beside this interpreter, the same file when the tests run from the README's venv;
- injection, so that every run is seconds long: ``coopctl run`` and ``coopctl
  sweep`` get ``--set run.duration=0.05 --no-record --out <tmp>/cmd-<n>``
  appended (the last ``--set`` of a key and the last ``--out`` win, so these
  override the page's own); ``coopctl validate`` gets ``--duration 0.05 --out
  <tmp>/cmd-<n>``; ``coopctl describe`` runs as written;
- any other command, or a shell operator other than ``&&`` (``|``, ``;``, ``>``,
  ...), fails the test.

The relative links of every page (``[text](path#anchor)``) must resolve: the file
or folder exists, and an anchor names a heading of the target page (GitHub's
anchors); a moved or renamed page or section fails ``test_links_resolve``.

About 60 s of CPU in all, 60 to 75 s on a loaded 2-core machine (each shell command
and each sweep worker starts an interpreter), hence ``slow``.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: The pages whose blocks are run: the README, then docs/*.md in name order.
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)\s*$")
NOT_RUN = re.compile(r"^<!-- not run by tests/test_readme\.py: (.+\S) -->\s*$")
#: Appended to each ``coopctl <subcommand>`` (``{out}``: a fresh folder); None: refused.
INJECT: dict[str, tuple[str, ...]] = {
    "run": ("--set", "run.duration=0.05", "--no-record", "--out", "{out}"),
    "sweep": ("--set", "run.duration=0.05", "--no-record", "--out", "{out}"),
    "validate": ("--duration", "0.05", "--out", "{out}"),
    "describe": (),
}
OPERATORS = {"|", "||", ";", ";;", "&", ">", ">>", "<", "(", ")"}

pytestmark = pytest.mark.slow


@dataclass(frozen=True)
class Block:
    """One fenced block: its language, the line of its opening fence, its text, why it
    is not run (None: it is), and its page (relative to the repository root)."""

    lang: str
    line: int
    code: str
    not_run: str | None = None
    page: str = "README.md"

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"


def _page_name(path: Path) -> str:
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name


def readme_blocks(path: Path = README) -> list[Block]:
    """Every fenced block of ``path``, in order."""
    page = _page_name(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m:
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"),
                       None)
            if end is None:
                raise AssertionError(f"{page}:{i + 1}: fence never closed")
            why = NOT_RUN.match(lines[i - 1]) if i else None
            blocks.append(Block(m.group(1), i + 1, "\n".join(lines[i + 1:end]) + "\n",
                                why.group(1) if why else None, page))
            i = end
        i += 1
    return blocks


BLOCKS = [b for page in PAGES for b in readme_blocks(page)]


def _params(langs: tuple[str, ...]) -> list[object]:
    return [pytest.param(b, id=f"{b.where}-{b.lang}", marks=() if b.not_run is None
                         else pytest.mark.skip(reason=f"{b.where}: {b.not_run}"))
            for b in BLOCKS if b.lang in langs]


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A temporary working directory with ``configs`` linked to the repository's."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "configs").symlink_to(ROOT / "configs", target_is_directory=True)
    monkeypatch.chdir(work)
    return work


def test_readme_has_examples_of_known_kinds() -> None:
    """The parse found the pages and their examples (so the tests below are not
    vacuous): the README's two commands, the docs pages' Python and shell examples;
    and every fenced block is Python or shell, ``yaml`` (loaded; a tune space file
    validated), or ``text``: printed output shown as an example, which is not run."""
    assert len(PAGES) >= 8, [p.name for p in PAGES]
    langs = [b.lang for b in BLOCKS]
    assert langs.count("python") >= 4 and langs.count("sh") >= 3, langs
    assert [b.lang for b in BLOCKS if b.page == "README.md"].count("sh") >= 2
    other = [f"{b.where} ({b.lang or 'no language'})" for b in BLOCKS
             if b.lang not in ("python", "sh", "text", "yaml")]
    assert not other, f"fenced blocks this test does not know how to run: {other}"


@pytest.mark.parametrize("block", _params(("python",)))
def test_python_example_runs(block: Block, workdir: Path) -> None:
    """The block runs as written in a fresh namespace (see the module docstring)."""
    code = compile("\n" * block.line + block.code, str(ROOT / block.page), "exec")
    try:
        exec(code, {"__name__": "__readme__"})
    except Exception as exc:
        raise AssertionError(f"{block.where}: the Python example fails: "
                             f"{type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize("block", _params(("yaml",)))
def test_yaml_example_is_valid(block: Block, tmp_path: Path) -> None:
    """A YAML block loads; a tune space file (``parameters`` and ``objectives``) passes
    :func:`coopctl.load_space` against configs/paper_flexible.yaml, every key, range
    end and variant applied to that config."""
    import yaml

    from coopctl.app.tune_space import load_space

    data = yaml.safe_load(block.code)
    assert isinstance(data, dict), block.where
    if {"parameters", "objectives"} <= set(data):
        path = tmp_path / "space.yaml"
        path.write_text(block.code)
        load_space(path, ROOT / "configs" / "paper_flexible.yaml")


def shell_commands(code: str) -> list[list[str]]:
    """The commands of a shell block: continuations joined, comments dropped, split at
    ``&&``; another shell operator is an error."""
    text = re.sub(r"\\\n", " ", code)
    out: list[list[str]] = []
    for line in text.splitlines():
        lex = shlex.shlex(line, posix=True, punctuation_chars=True)
        lex.whitespace_split = True
        cmd: list[str] = []
        for tok in lex:
            if tok == "&&":
                out.append(cmd)
                cmd = []
            elif tok in OPERATORS:
                raise AssertionError(f"shell operator {tok!r} in {line!r}: only && is run")
            else:
                cmd.append(tok)
        if cmd:
            out.append(cmd)
    return [c for c in out if c]


def _skipped(cmd: list[str]) -> bool:
    """Install commands (venv, pip) and the test command: what CI runs to get here."""
    prog = Path(cmd[0]).name
    if re.fullmatch(r"python[0-9.]*", prog):
        return cmd[1:3] in (["-m", "venv"], ["-m", "pip"])
    return prog in ("pip", "pip3", "pytest")


def _coopctl() -> str:
    here = Path(sys.executable).parent / "coopctl"
    found = str(here) if here.exists() else shutil.which("coopctl")
    assert found, "no coopctl script beside this interpreter nor on PATH: pip install -e ."
    return found


def test_parsing_rules(tmp_path: Path) -> None:
    """The fence, marker, shell parse and skip rules on made-up text."""
    doc = tmp_path / "README.md"
    doc.write_text("text\n```python\nx = 1\n```\n<!-- not run by tests/test_readme.py: "
                   "why -->\n```sh\nls\n```\n")
    assert readme_blocks(doc) == [Block("python", 2, "x = 1\n"), Block("sh", 6, "ls\n", "why")]
    assert readme_blocks(doc)[1].where == "README.md:6"
    cmds = shell_commands("python3.11 -m venv .venv && .venv/bin/pip install -e '.[test]' "
                          "&& .venv/bin/pytest -q\n"
                          ".venv/bin/coopctl run a.yaml --set 'k=[1, 2]' \\\n"
                          "    --no-record   # a comment\n")
    assert cmds == [["python3.11", "-m", "venv", ".venv"],
                    [".venv/bin/pip", "install", "-e", ".[test]"], [".venv/bin/pytest", "-q"],
                    [".venv/bin/coopctl", "run", "a.yaml", "--set", "k=[1, 2]", "--no-record"]]
    assert [_skipped(c) for c in cmds] == [True, True, True, False]
    with pytest.raises(AssertionError, match="operator '\\|'"):
        shell_commands("coopctl run a.yaml | tee log\n")


@pytest.mark.parametrize("block", _params(("sh",)))
def test_shell_example_runs(block: Block, workdir: Path) -> None:
    """Each command of the block, with the rules of the module docstring."""
    ran = 0
    for n, cmd in enumerate(shell_commands(block.code)):
        if _skipped(cmd):
            continue
        where = f"{block.where}: {shlex.join(cmd)}"
        assert Path(cmd[0]).name == "coopctl", f"{where}: no rule to run this command"
        sub = cmd[1] if len(cmd) > 1 else ""
        assert sub in INJECT, f"{where}: no rule for 'coopctl {sub}'"
        out = workdir.parent / f"cmd-{n}"
        argv = [_coopctl(), *cmd[1:], *(a.format(out=out) for a in INJECT[sub])]
        proc = subprocess.run(argv, cwd=workdir, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, (f"{where}: exit code {proc.returncode}\n"
                                      f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
        ran += 1
    if not ran:
        pytest.skip(f"{block.where}: install / test commands only (CI runs them)")



LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*$")


def _prose(path: Path) -> list[str]:
    """The lines of a page outside its fenced blocks."""
    out, fenced = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line) or (fenced and line.strip() == "```"):
            fenced = not fenced
        elif not fenced:
            out.append(line)
    return out


def anchors(path: Path) -> set[str]:
    """GitHub's anchors of a page's headings: links to their text, code marks and
    punctuation dropped, lower case, spaces to hyphens; ``-1``, ``-2``, ... on repeats."""
    found: set[str] = set()
    seen: dict[str, int] = {}
    for line in _prose(path):
        m = HEADING.match(line)
        if m:
            text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", m.group(1)).replace("`", "")
            slug = re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def test_anchor_rules(tmp_path: Path) -> None:
    """The anchor rule on made-up headings (a fenced ``#`` line is no heading)."""
    page = tmp_path / "page.md"
    page.write_text("# Status: not reached yet\n## `arms.<i>.ik`\n## Flexible objects "
                    "(a < d + N)\n## Plant\n## Plant\n```sh\n# not a heading\n```\n")
    assert anchors(page) == {"status-not-reached-yet", "armsiik", "flexible-objects-a--d--n",
                             "plant", "plant-1"}


@pytest.mark.parametrize("page", PAGES, ids=[_page_name(p) for p in PAGES])
def test_links_resolve(page: Path) -> None:
    """Every relative link of the page names an existing file or folder, and its
    ``#anchor`` (if any) a heading of the target page."""
    bad = []
    for line in _prose(page):
        for target in LINK.findall(re.sub(r"`[^`]*`", "", line)):
            if re.match(r"[a-z]+:", target):
                continue                      # http(s), mailto: not checked here
            file, _, anchor = target.partition("#")
            dest = (page.parent / file).resolve() if file else page
            if not dest.exists():
                bad.append(f"{target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                bad.append(f"{target} (no heading with that anchor)")
    assert not bad, f"{_page_name(page)}: broken links: {bad}"
