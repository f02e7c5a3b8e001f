"""The command tree's shape: ``svmpc VERB [NAME | --scenario F]``, every help on one screen, and the shape's
bad input as one line with exit status 2 (nothing is computed: these run in seconds)."""

from __future__ import annotations

import pytest
import typer
from typer.testing import CliRunner

from svmpc.cli.app import _register_commands, app
from svmpc.cli.command_shape import KINDS, SystemGroup
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
EXAMPLE = {  # one scenario file of each kind
    "planar": ROOT / "examples" / "dubins4d_gusts.toml",
    "arm": ROOT / "examples" / "arms" / "panda_table.toml",
    "dubins": ROOT / "svmpc" / "config" / "scenarios" / "dubins.toml",
    "kuka": ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml",
}
VERBS = {"value", "verify", "run", "study", "compare", "stress", "bench", "sweep", "doctor"}
SHORTCUTS = {"dubins", "kuka"}  # svmpc dubins | kuka: svmpc study dubins | kuka
EXTRA: set[tuple[str, str]] = set()  # (verb, command) pairs allowed outside the shape: none today
MAX_LINES, COLUMNS = 40, 100

_register_commands()
TREE = typer.main.get_command(app)


def _paths(command, path: tuple[str, ...] = ()):  # every invocable help: (argv before --help, command)
    yield path, command
    for name in getattr(command, "commands", {}):
        sub = command.commands[name]
        if sub.hidden:  # a scenario kind: reached only as --scenario F
            yield (*path, "--scenario", str(EXAMPLE[name])), sub
        elif path == () and name in SHORTCUTS:  # an alias of svmpc study dubins | kuka
            yield ("study", name), sub
        else:
            yield from _paths(sub, (*path, name))


HELPS = list(_paths(TREE))


@pytest.mark.parametrize("path", [p for p, _ in HELPS], ids=lambda p: " ".join(p).replace(str(ROOT) + "/", "") or "svmpc")
def test_every_help_fits_a_screen(path):
    done = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": str(COLUMNS)}, terminal_width=COLUMNS)
    assert done.exit_code == 0, done.output
    lines = done.output.splitlines()
    assert len(lines) <= MAX_LINES, f"svmpc {' '.join(path)} --help: {len(lines)} lines\n{done.output}"
    assert max(len(line) for line in lines) <= COLUMNS


def test_the_root_has_the_verbs_and_the_paper_shortcuts():
    assert set(TREE.commands) == VERBS | SHORTCUTS


@pytest.mark.parametrize("name", sorted(SHORTCUTS))
def test_svmpc_dubins_and_kuka_are_the_studies_of_the_shipped_files(name, tmp_path, svmpc_main):
    status, out, _ = svmpc_main([name, "--help"], tmp_path)
    out = " ".join(out.split())
    assert status == 0 and "svmpc study --scenario" in out and f"{name}.toml" in out


@pytest.mark.parametrize("verb", sorted(VERBS - {"bench", "doctor"}))
def test_every_verb_takes_a_system_or_a_scenario(verb):
    group = TREE.commands[verb]
    assert isinstance(group, SystemGroup) and group.kinds(), verb
    for name, command in group.commands.items():
        if (verb, name) in EXTRA:
            continue
        assert name in KINDS, f"svmpc {verb} {name}: not a system nor a scenario kind"
        assert command.hidden, name  # reached as --scenario F or a shipped name
        assert any("--scenario" in p.opts for p in command.params), f"svmpc {verb} {name} has no --scenario"


def test_bench_takes_a_benchmark_name_and_a_scenario():
    for name, command in TREE.commands["bench"].commands.items():
        assert any("--scenario" in p.opts for p in command.params), name


@pytest.mark.parametrize("args, fragment", [
    (["study"], "give a scenario name (dubins | kuka | kuka-paper) or --scenario F"),
    (["study", "--trials", "3"], "give a scenario name (dubins | kuka | kuka-paper) or --scenario F"),
    (["run"], "give a scenario name (dubins | kuka | kuka-paper) or --scenario F"),
    (["sweep"], "give a scenario name (dubins | kuka | kuka-paper) or --scenario F"),
    (["study", "unicycle", "--trials", "3"], "unknown system 'unicycle'"),
    (["study", "unicycle3d"], "--scenario examples/unicycle3d.toml"),
    (["study", "planar"], "unknown system 'planar'"),
    (["study", "dubins", "--scenario", EXAMPLE["planar"]], "not both"),
    (["study", "--scenario", EXAMPLE["planar"], "dubins"], "not both"),
    (["study", "--scenario", EXAMPLE["planar"], "kuka"], "not both"),
    (["study", "kuka", "--scenario", EXAMPLE["arm"]], "not both"),
    (["sweep", "--scenario", "OLD_KUKA"], "the [arm] + [cylinder] format is gone"),
    (["study", "--scenario", ROOT / "pyproject.toml"], "not a scenario file"),
    (["study", "--scenario", ROOT / "missing.toml"], "missing.toml"),
    (["study", "--scenario"], "--scenario needs a scenario file"),
    (["arm", "--scenario", EXAMPLE["arm"]], "'svmpc arm --scenario F' is now 'svmpc study --scenario F'"),
    (["robustness", "--scenario", EXAMPLE["planar"]], "is now 'svmpc compare --scenario F --robust'"),
    (["compare", "--arm"], "is now 'svmpc compare kuka'"),
    (["compare", "--scenario", EXAMPLE["planar"], "--robust", "--controllers", "sv-mpc"], "drop --controllers"),
])
def test_shape_errors_are_one_line_exit_2(args, fragment, svmpc_main, tmp_path):
    if "OLD_KUKA" in args:  # a file in the removed paper-iiwa format
        old = tmp_path.parent / "old_kuka.toml"
        old.write_text('name = "old"\n[arm]\ntorque_limits = [1.0]\n[cylinder]\nradius = 0.1\n')
        args = [str(old) if a == "OLD_KUKA" else a for a in args]
    status, _, err = svmpc_main(args, tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and fragment in lines[0], lines
    assert not any(tmp_path.iterdir())  # refused before anything is written


@pytest.mark.parametrize("verb, kind, marker", [
    ("study", "planar", "--horizons"),
    ("study", "arm", "--plant-damping"),
    ("study", "dubins", "--horizons"),
    ("study", "kuka", "--plant-damping"),
    ("run", "arm", "--goal"),
    ("compare", "planar", "--robust"),
    ("compare", "arm", "rad/s^2"),
    ("stress", "arm", "--families"),
    ("sweep", "arm", "margin"),
    ("stress", "dubins", "--families"),
    ("value", "dubins", "--allow-unconverged"),
    ("run", "dubins", "--planner-url"),
    ("verify", "dubins", "--levels"),
])
def test_a_scenario_runs_its_kinds_command(verb, kind, marker):
    done = CliRunner().invoke(app, [verb, "--scenario", str(EXAMPLE[kind]), "--help"], env={"COLUMNS": "100"},
                              terminal_width=100)
    assert done.exit_code == 0 and marker in done.output, done.output
    assert f"svmpc {verb} --scenario" in " ".join(done.output.split())  # the usage line names what was typed
