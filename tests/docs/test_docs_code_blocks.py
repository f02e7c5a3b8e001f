"""Every code block in README.md and docs/**/*.md is checked by this file (issue 21).

Blocks are read as CommonMark (markdown-it-py, which rich brings): fenced blocks and indented ones.
By language:

- ``python``: executed; the blocks of one page in order in one namespace, in the page's temporary
  working directory (a copy of ``examples/`` and ``svmpc/config/scenarios/`` is there, so the docs'
  relative paths resolve), each with a timeout. The python blocks of a page in ``RUN_ELSEWHERE`` are
  run by that page's own test instead (never twice).
- ``bash``, ``console``, ``sh``, ``shell`` and blocks without a language: command lines. In a block with
  ``$ `` prompts only the prompted lines are commands (the rest is output); a ``\\`` continues a line,
  ``#`` starts a comment and ``&&`` / ``;`` separate commands, as in a shell.

  - ``svmpc ...`` (or ``.venv/bin/svmpc``): always parsed against the click command tree (every word of
    the command path and every option must exist); then run in the page's temporary directory as a
    subprocess, which must exit 0. A synopsis line (one with ``[--option ...]``) is parse-only: its
    command path and option names are checked.
  - ``python path/script.py ...``: the script must exist and every ``--option`` used must appear in
    its source as a string literal.
  - anything else (``pip``, ``git``, ``ray``, ``bash .ci/run``, ``python -m pytest``...): not run.
- ``text``, ``toml``, ``json`` and any other language: data, not run.

Markers are HTML comment lines directly above a block (several may stack; invisible once rendered):

- ``<!-- test: slow -->``: run only under ``pytest -m slow`` (its commands are still parsed by default).
- ``<!-- test: skip REASON -->``: never run (a reason is required); each one is a pytest skip with it.
- ``<!-- test: env KEY=VALUE -->``: an environment variable for this block's code or commands.
- ``<!-- test: expect-exit N -->``: this block's svmpc commands must exit with status N.
- ``<!-- file: NAME -->``: the block's text is written to NAME in the temporary directory before the
  page's later blocks run (a doc can show a scenario file, then run it).

``python tests/docs/test_docs_code_blocks.py`` prints every block with what is done with it.
"""

from __future__ import annotations

import functools
import os
import re
import shlex
import shutil
import signal
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
PAGES = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.md"))]
# Pages whose python blocks another test runs as written, with checks of their own.
RUN_ELSEWHERE = {"docs/arms.md": "tests/docs/test_docs_arms.py",
                 "docs/custom_systems.md": "tests/docs/test_docs_custom_systems.py"}
SHELL = {"bash", "console", "sh", "shell", ""}
TIMEOUT_S = 300  # one block or command in the default suite (a hang guard: a first study certifies its value)
SLOW_TIMEOUT_S = 3 * 3600  # one block or command under -m slow (full studies, training)
COPIED = ["examples", "svmpc/config/scenarios"]  # what the docs' relative paths name
MARKER = re.compile(r"^\s*<!--\s*(test|file):\s*(.*?)\s*-->\s*$")
SYNOPSIS = re.compile(r"(^|\s)\[[^\]]*\]")  # an optional part in brackets: [--trials N]
PYTHON = re.compile(r"^python(3(\.\d+)?)?$")


@dataclass
class Block:
    """One code block of a page and the markers above it."""

    page: str
    line: int  # 1-based line of the fence (or of an indented block's first line)
    lang: str  # the fence's info word; "" for an indented or unlabeled block
    text: str
    slow: bool = False
    skip: str | None = None
    env: dict[str, str] = field(default_factory=dict)
    expect_exit: int = 0
    file: str | None = None

    @property
    def where(self) -> str:
        """``page:line``, for messages and test ids."""
        return f"{self.page}:{self.line}"

    @property
    def kind(self) -> str:
        """``python``, ``shell`` or ``data``."""
        return "python" if self.lang == "python" else "shell" if self.lang in SHELL else "data"


@dataclass
class Command:
    """One simple command of a shell block."""

    block: Block
    argv: list[str]  # without the program name for svmpc; the whole command otherwise
    kind: str  # "svmpc", "script" or "other"
    env: dict[str, str]
    synopsis: bool = False

    @property
    def text(self) -> str:
        """The command as a shell line."""
        if self.synopsis:
            return " ".join(["svmpc", *self.argv])
        return shlex.join(["svmpc", *self.argv] if self.kind == "svmpc" else self.argv)


def read_blocks(page: str) -> list[Block]:
    """The code blocks of ``page`` (relative to the repository root), with their markers."""
    from markdown_it import MarkdownIt

    source = (ROOT / page).read_text()
    lines = source.splitlines()
    blocks = []
    for token in MarkdownIt("commonmark").parse(source):
        if token.type not in ("fence", "code_block"):
            continue
        start = token.map[0]
        block = Block(page, start + 1, token.info.split()[0] if token.info.strip() else "", token.content)
        above = start - 1
        while above >= 0 and (marker := MARKER.match(lines[above])):
            _apply_marker(block, marker.group(1), marker.group(2))
            above -= 1
        blocks.append(block)
    return blocks


def _apply_marker(block: Block, family: str, body: str) -> None:
    """Set ``block``'s fields from one marker; an unknown or incomplete marker is an error."""
    word, _, rest = body.partition(" ")
    rest = rest.strip()
    if family == "file":
        if not body or "/" in body or body.startswith("."):
            raise ValueError(f"{block.where}: <!-- file: NAME --> needs a plain file name, got {body!r}")
        block.file = body
    elif word == "slow" and not rest:
        block.slow = True
    elif word == "skip":
        if not rest:
            raise ValueError(f"{block.where}: <!-- test: skip --> needs a reason")
        block.skip = rest
    elif word == "env" and re.fullmatch(r"[A-Za-z_]\w*=\S*", rest):
        key, _, value = rest.partition("=")
        block.env[key] = value
    elif word == "expect-exit" and rest.isdigit():
        block.expect_exit = int(rest)
    else:
        raise ValueError(f"{block.where}: unknown test marker {body!r} (slow, skip REASON, env K=V, "
                         "expect-exit N)")


def shell_commands(block: Block) -> list[Command]:
    """The simple commands of a shell block, classified."""
    raw = block.text.splitlines()
    prompted = any(line.startswith("$ ") for line in raw)
    logical, current, continuing = [], "", False
    for line in raw:
        if not continuing:
            if prompted and not line.startswith("$ "):
                continue
            line = line[2:] if prompted else line
        current += line.rstrip("\\").rstrip() + " " if line.rstrip().endswith("\\") else line
        continuing = line.rstrip().endswith("\\")
        if not continuing:
            logical.append(current)
            current = ""
    commands = []
    for line in logical:
        if SYNOPSIS.search(line):  # svmpc verb --opt [--opt VALUE] ..., maybe over several lines
            words = re.sub(r"[\[\]|]", " ", line).split()
            if words and Path(words[0]).name == "svmpc":
                commands.append(Command(block, words[1:], "svmpc", {}, True))
            elif commands and commands[-1].synopsis:
                commands[-1].argv.extend(words)
            continue
        lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|")
        lexer.whitespace_split, lexer.commenters = True, "#"
        try:
            tokens = list(lexer)
        except ValueError:  # not shell (a formula with a quote): kept as words, never run
            tokens = line.split()
        part: list[str] = []
        for token in [*tokens, ";"]:
            if token in (";", "&&", "||", "|", "&"):
                if part:
                    commands.append(_classify(block, part))
                part = []
            else:
                part.append(token)
    return commands


def _classify(block: Block, words: list[str]) -> Command:
    """One simple command: svmpc, a python script, or another program."""
    env = dict(block.env)
    while words and re.fullmatch(r"[A-Za-z_]\w*=\S*", words[0]):
        key, _, value = words.pop(0).partition("=")
        env[key] = value
    program = Path(words[0]).name if words else ""
    if program == "svmpc":
        return Command(block, words[1:], "svmpc", env)
    if PYTHON.match(program) and len(words) > 1 and words[1].endswith(".py"):
        return Command(block, words, "script", env)
    return Command(block, words, "other", env)


@functools.cache
def _cli():
    """The click command tree of ``svmpc`` with every sub-command registered."""
    import typer

    from svmpc.cli import app as app_module

    register = getattr(app_module, "_register_commands", None)
    if register is not None:
        register()
    return typer.main.get_command(app_module.app)


def _is_group(command: object) -> bool:
    """Whether a command of the tree has sub-commands (typer may vendor its own click: duck-typed)."""
    return hasattr(command, "commands") and hasattr(command, "resolve_command")


def parse_svmpc(argv: list[str]) -> str:
    """Resolve ``svmpc ARGV``'s command path and options against the CLI; returns the path, or raises."""
    command, path = _cli(), ["svmpc"]
    ctx = command.make_context("svmpc", list(argv), resilient_parsing=False)
    while _is_group(command):
        rest = [*getattr(ctx, "_protected_args", getattr(ctx, "protected_args", [])), *ctx.args]
        if not rest:
            if command.invoke_without_command:
                break
            raise AssertionError(f"'{' '.join(path)}' needs a sub-command")
        name, command, rest = command.resolve_command(ctx, rest)
        path.append(name)
        ctx = command.make_context(name, rest, parent=ctx, resilient_parsing=False)
    return " ".join(path)


def check_synopsis(argv: list[str]) -> None:
    """A synopsis's command path exists and every ``--option`` it names is an option of that command."""
    from svmpc.cli.command_shape import ALIASES
    from svmpc.scenarios.shipped import shipped_names, shipped_path

    if argv and argv[0] in ALIASES:  # svmpc dubins ...: svmpc study dubins ...
        argv = [*ALIASES[argv[0]], *argv[1:]]
    command, path = _cli(), ["svmpc"]
    for index, word in enumerate(argv):
        if not _is_group(command) or word not in command.commands:
            if hasattr(command, "kinds") and word in shipped_names():  # svmpc VERB NAME: --scenario <its file>
                argv = [*argv[:index], "--scenario", str(shipped_path(word).relative_to(ROOT)), *argv[index + 1:]]
            break
        command, path = command.commands[word], [*path, word]
    targets = [command]
    if hasattr(command, "kinds") and "--scenario" in argv:  # a verb routing --scenario F by F's kind
        given = argv[argv.index("--scenario") + 1] if argv.index("--scenario") + 1 < len(argv) else ""
        if (ROOT / given).is_file():
            from svmpc.cli.command_shape import scenario_kind

            targets = [command.commands[scenario_kind(ROOT / given)]]
        else:  # a placeholder (F): any kind the verb runs
            targets = [command.commands[kind] for kind in command.kinds()]
    known = {opt for target in targets for param in target.params for opt in (*param.opts, *param.secondary_opts)}
    options = {re.sub(r"=.*", "", w) for w in argv if w.startswith("--")}
    unknown = sorted(options - known)
    if unknown:
        raise AssertionError(f"'{' '.join(path)}' has no option {', '.join(unknown)}")


def check_script(command: Command) -> None:
    """``python SCRIPT --opt ...``: the script exists and names every option it is given."""
    script = ROOT / command.argv[1]
    assert script.is_file(), f"{command.block.where}: no file {command.argv[1]}"
    source = script.read_text()
    for word in command.argv[2:]:
        option = word.split("=")[0]
        if option.startswith("--") and f'"{option}"' not in source and f"'{option}'" not in source:
            raise AssertionError(f"{command.block.where}: {command.argv[1]} has no option {option}")


def status(block: Block) -> str:
    """What the default suite does with ``block`` (the slow suite also runs the ``slow`` ones)."""
    if block.kind == "data":
        return f"file {block.file}" if block.file else "data"
    if block.skip:
        return f"skip: {block.skip}"
    if block.kind == "python":
        return f"run by {RUN_ELSEWHERE[block.page]}" if block.page in RUN_ELSEWHERE else \
            "slow" if block.slow else "run"
    kinds = {c.kind if not c.synopsis else "synopsis" for c in shell_commands(block)}
    if "svmpc" in kinds:
        return "slow (parsed)" if block.slow else "run"
    return "parse-only" if kinds & {"synopsis", "script"} else "not run"


@functools.cache
def all_blocks() -> tuple[Block, ...]:
    """Every block of every page."""
    return tuple(block for page in PAGES for block in read_blocks(page))


def _runs(block: Block, slow: bool) -> bool:
    """Whether a run of the page (default or slow) executes ``block``."""
    if block.skip or block.kind == "data" or (block.slow and not slow):
        return False
    if block.kind == "python":
        return block.page not in RUN_ELSEWHERE
    return any(c.kind == "svmpc" and not c.synopsis for c in shell_commands(block))


def _pages_to_run(slow: bool) -> list[str]:
    """Pages with a block that the default (or the slow) run executes; slow: only pages with a slow one."""
    blocks = all_blocks()
    return [page for page in PAGES
            if any(b.page == page and _runs(b, slow) and (b.slow or not slow) for b in blocks)]


class _Timeout(Exception):
    """A python block ran past its time."""


def _exec_python(block: Block, namespace: dict, timeout_s: int) -> None:
    """Execute one python block in ``namespace`` within ``timeout_s`` seconds."""
    def expire(signum, frame):
        raise _Timeout(f"{block.where}: python block ran past {timeout_s} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(timeout_s)
    saved = {key: os.environ.get(key) for key in block.env}
    os.environ.update(block.env)
    try:
        code = compile(block.text, f"{block.where}", "exec")
        exec(code, namespace)  # noqa: S102 - the project's own documentation
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _run_svmpc(command: Command, cwd: Path, timeout_s: int) -> None:
    """Run one svmpc command in ``cwd`` (in this process: tests/cli_runner.py); it must exit with the block's status."""
    from cli_runner import svmpc_in_process

    def expire(signum, frame):
        raise _Timeout(f"{command.block.where}: '{command.text}' ran past {timeout_s} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(timeout_s)
    try:
        done = svmpc_in_process(*command.argv, cwd=cwd, env=dict(command.env))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    if done.returncode != command.block.expect_exit:
        tail = "\n".join((done.stdout + done.stderr).splitlines()[-15:])
        raise AssertionError(f"{command.block.where}: '{command.text}' exited {done.returncode}, "
                             f"expected {command.block.expect_exit}\n{tail}")


def run_page(page: str, workdir: Path, slow: bool) -> list[str]:
    """Run the page's blocks in order in ``workdir``; returns what ran, one line each."""
    for name in COPIED:
        shutil.copytree(ROOT / name, workdir / name)
    timeout_s = SLOW_TIMEOUT_S if slow else TIMEOUT_S
    namespace: dict = {"__name__": "__docs__"}
    ran = []
    cwd = Path.cwd()
    os.chdir(workdir)
    try:
        for block in read_blocks(page):
            if block.file and not block.skip:
                (workdir / block.file).write_text(block.text)
            if not _runs(block, slow):
                continue
            if block.kind == "python":
                _exec_python(block, namespace, timeout_s)
                ran.append(f"{block.where} python")
                continue
            for command in shell_commands(block):
                if command.kind == "svmpc" and not command.synopsis:
                    _run_svmpc(command, workdir, timeout_s)
                    ran.append(f"{block.where} {command.text}")
    finally:
        os.chdir(cwd)
    return ran


def test_every_marker_is_valid_and_every_block_known():
    """Markers parse (an unknown one or a skip without a reason fails) and every block has a status."""
    blocks = all_blocks()
    assert blocks
    for page, test in RUN_ELSEWHERE.items():  # a page handed to another test is run by it
        assert (ROOT / test).is_file() and page in PAGES, f"{page}: its python blocks' test {test} is gone"
    for block in blocks:
        assert status(block)
    print("\n".join(f"{b.where} [{b.lang or 'plain'}] {status(b)}" for b in blocks))


@pytest.mark.parametrize("page", PAGES)
def test_doc_commands_parse(page):
    """Every svmpc command of the page names real commands and options; every script line its script's."""
    import typer

    problems = []
    for block in read_blocks(page):
        if block.kind != "shell":
            continue
        for command in shell_commands(block):
            try:
                if command.kind == "svmpc":
                    (check_synopsis if command.synopsis else parse_svmpc)(command.argv)
                elif command.kind == "script":
                    check_script(command)
            except (typer.TyperException, AssertionError) as exc:  # click's usage errors, the checks' own
                message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
                problems.append(f"{block.where}: '{command.text}': {message}")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("page", _pages_to_run(slow=False))
def test_doc_page_runs(page, tmp_path):
    """The page's blocks that are not marked slow or skipped run, in order, in a temporary directory."""
    ran = run_page(page, tmp_path, slow=False)
    assert ran


@pytest.mark.slow
@pytest.mark.parametrize("page", _pages_to_run(slow=True))
def test_doc_page_runs_with_slow_blocks(page, tmp_path):
    """With ``-m slow``: every block of the page that is not skipped runs, in order, slow ones included."""
    assert run_page(page, tmp_path, slow=True)


@pytest.mark.parametrize("where", [b.where for b in all_blocks() if b.skip and b.kind != "data"])
def test_doc_block_skipped(where):
    """Each block marked skip is reported as a skip with its reason (never skipped silently)."""
    block = next(b for b in all_blocks() if b.where == where)
    pytest.skip(f"{where}: {block.skip}")


SAMPLE = """\
<!-- file: cfg.toml -->
```toml
answer = 42
```

```python
import os, tomllib
data = tomllib.loads(open("cfg.toml").read())
```

<!-- test: env SVMPC_DOCS_SAMPLE=yes -->
```python
assert data["answer"] == 42 and os.environ["SVMPC_DOCS_SAMPLE"] == "yes"
```

<!-- test: expect-exit 2 -->
```console
$ svmpc study --scenario missing.toml
svmpc: error: scenario file not found: missing.toml
```

<!-- test: slow -->
    svmpc dubins --trials 100 && pip install nothing

<!-- test: skip never meant to run -->
```python
raise RuntimeError("a skipped block ran")
```

    svmpc stress dubins [--trials 500] [--horizon 20]
    python benchmarks/same_results.py A B
"""


def test_harness_on_a_sample_page(tmp_path):
    """The harness itself: file, env and expect-exit markers, one namespace per page, what runs."""
    page = tmp_path / "sample.md"
    page.write_text(SAMPLE)
    blocks = read_blocks(str(page))
    assert [status(b) for b in blocks] == ["file cfg.toml", "run", "run", "run", "slow (parsed)",
                                          "skip: never meant to run", "parse-only"]
    assert [c.kind for c in shell_commands(blocks[4])] == ["svmpc", "other"]
    for command in shell_commands(blocks[-1]):
        check_synopsis(command.argv) if command.synopsis else check_script(command)
    ran = run_page(str(page), tmp_path / "work", slow=False)
    assert [line.split(" ", 1)[1] for line in ran] == ["python", "python", "svmpc study --scenario missing.toml"]


@pytest.mark.parametrize("text, error", [
    ("<!-- test: skip -->\n```python\npass\n```\n", "needs a reason"),
    ("<!-- test: fast -->\n```python\npass\n```\n", "unknown test marker"),
    ("<!-- file: ../x.toml -->\n```toml\n```\n", "plain file name"),
])
def test_harness_refuses_bad_markers(tmp_path, text, error):
    """A marker the harness does not know, or a skip without its reason, is an error, not ignored."""
    (tmp_path / "bad.md").write_text(text)
    with pytest.raises(ValueError, match=error):
        read_blocks(str(tmp_path / "bad.md"))


@pytest.mark.parametrize("line, error", [
    ("svmpc nosuch-verb --trials 2", "No such command"),
    ("svmpc stress dubins --no-such-option 1", "No such option"),
    ("svmpc stress dubins [--trials 500] [--no-such-option X]", "has no option --no-such-option"),
    ("python benchmarks/same_results.py --no-such-option", "has no option --no-such-option"),
    ("python benchmarks/no_such_script.py", "no file"),
])
def test_harness_flags_wrong_commands(tmp_path, line, error):
    """A doc naming a command, an option or a script that does not exist fails the parse check."""
    (tmp_path / "wrong.md").write_text(f"```bash\n{line}\n```\n")
    (command,) = shell_commands(read_blocks(str(tmp_path / "wrong.md"))[0])
    check = check_script if command.kind == "script" else check_synopsis if command.synopsis else parse_svmpc
    with pytest.raises(Exception, match=error):
        check(command.argv if command.kind == "svmpc" else command)


def test_harness_fails_on_a_failing_block(tmp_path):
    """A python block that raises fails its page."""
    (tmp_path / "failing.md").write_text("```python\nassert 1 == 2, 'the doc is wrong'\n```\n")
    with pytest.raises(AssertionError, match="the doc is wrong"):
        run_page(str(tmp_path / "failing.md"), tmp_path / "work", slow=False)


if __name__ == "__main__":
    for block in all_blocks():
        print(f"{block.where}\t{block.lang or 'plain'}\t{status(block)}")
        if block.kind == "shell":
            for command in shell_commands(block):
                if command.kind != "other":
                    print(f"\t{command.kind}{' synopsis' if command.synopsis else ''}: {command.text}")
