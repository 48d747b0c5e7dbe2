"""Every code example of README.md runs as written.

The fenced blocks are read from README.md when the tests are collected (never
copied here): one test per block, named by the README line of its opening fence
(``README.md:139-python``), so a block that breaks fails its own test, which
names that line.  A fenced block in any other language fails too: a new kind of
example needs a rule here.  The one way to leave a block out is a comment on the
line just above its fence, ``<!-- not run by tests/test_readme.py: REASON -->``
(invisible on the rendered page); its test is then skipped with that reason,
which the test summary shows (today: the maintainers' upgrade of
``constraints.txt``, an unpinned install that rewrites that file).

Python blocks (```python) each run alone, in a fresh namespace of their own (not
one cumulative namespace: the README says that each example stands alone,
imports included, so a block may not use what an earlier one defined).  They run
in this interpreter, as written, with the working directory a temporary folder
holding a ``configs`` link to the repository's ``configs/``: the examples'
``configs/...`` paths resolve as from the repository root, and the folders they
write (``runs/``, ``validation/``, ``sweeps/``) land in the temporary folder.  A
traceback points at the README's own line numbers.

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
  override the README's own); ``coopctl validate`` gets ``--duration 0.05 --out
  <tmp>/cmd-<n>``; ``coopctl describe`` runs as written;
- any other command, or a shell operator other than ``&&`` (``|``, ``;``, ``>``,
  ...), fails the test.

About 40 s of CPU in all, 60 s on a loaded 2-core machine (each shell command and
each sweep worker starts an interpreter), hence ``slow``.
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
    """One fenced block: its language, the README line of its opening fence, its text,
    and why it is not run (None: it is)."""

    lang: str
    line: int
    code: str
    not_run: str | None = None


def readme_blocks(path: Path = README) -> list[Block]:
    """Every fenced block of ``path``, in order."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m:
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"),
                       None)
            if end is None:
                raise AssertionError(f"README.md:{i + 1}: fence never closed")
            why = NOT_RUN.match(lines[i - 1]) if i else None
            blocks.append(Block(m.group(1), i + 1, "\n".join(lines[i + 1:end]) + "\n",
                                why.group(1) if why else None))
            i = end
        i += 1
    return blocks


BLOCKS = readme_blocks()


def _params(langs: tuple[str, ...]) -> list[object]:
    return [pytest.param(b, id=f"README.md:{b.line}-{b.lang}", marks=() if b.not_run is None
                         else pytest.mark.skip(reason=f"README.md:{b.line}: {b.not_run}"))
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
    """The parse found the examples (so the tests below are not vacuous), and every
    fenced block is Python or shell, or ``text``: printed output shown as an
    example, which is not run."""
    langs = [b.lang for b in BLOCKS]
    assert langs.count("python") >= 4 and langs.count("sh") >= 3, langs
    other = [f"README.md:{b.line} ({b.lang or 'no language'})" for b in BLOCKS
             if b.lang not in ("python", "sh", "text")]
    assert not other, f"fenced blocks this test does not know how to run: {other}"


@pytest.mark.parametrize("block", _params(("python",)))
def test_python_example_runs(block: Block, workdir: Path) -> None:
    """The block runs as written in a fresh namespace (see the module docstring)."""
    code = compile("\n" * block.line + block.code, str(README), "exec")
    try:
        exec(code, {"__name__": "__readme__"})
    except Exception as exc:
        raise AssertionError(f"README.md:{block.line}: the Python example fails: "
                             f"{type(exc).__name__}: {exc}") from exc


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
        where = f"README.md:{block.line}: {shlex.join(cmd)}"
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
        pytest.skip(f"README.md:{block.line}: install / test commands only (CI runs them)")
