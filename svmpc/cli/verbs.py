"""The verbs of the ``svmpc`` command line, each ``svmpc VERB [SYSTEM | --scenario F]``.

The command modules (``scenario_commands``, ``arm_commands``, ``bench_commands``...) register their
commands on these; :mod:`svmpc.cli.app` imports them and runs the root.
"""

from __future__ import annotations

import typer

from svmpc.cli.command_shape import RootGroup, SystemGroup

ROOT_HELP = """Safety Value MPC: MPC with a Hamilton-Jacobi safety value function as terminal constraint.

Every verb has one shape: svmpc VERB [NAME | --scenario F] [OPTIONS]. NAME is a shipped scenario
(dubins: the paper's car; kuka: the paper's iiwa arm, checked whole;
kuka-paper: the same arm in the paper's end-effector-only setting); F is a scenario TOML, whose tables give its
kind: \\[system] planar (examples/*.toml), \\[robot] arm (examples/arms/). bench takes a benchmark
name first: svmpc bench NAME --scenario F. svmpc dubins and svmpc kuka are svmpc study dubins and
svmpc study kuka."""

PAPER_PANEL = "The paper's studies (svmpc study dubins | kuka)"

app = typer.Typer(
    name="svmpc",
    help=ROOT_HELP,
    cls=RootGroup,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _verb(name: str, help: str) -> typer.Typer:
    """A verb: svmpc NAME [SYSTEM | --scenario F] (svmpc.cli.command_shape)."""
    verb = typer.Typer(help=help, cls=SystemGroup, no_args_is_help=False)
    app.add_typer(verb, name=name)
    return verb


value_app = _verb("value", "Compute a safety value function.")
verify_app = _verb("verify", "Certify a safety value function's level (scenario approach; --deterministic adds "
                             "a check by interval bounds).")
run_app = _verb("run", "One rollout, or one task, of SV-MPC and of the baseline.")
study_app = _verb("study", "SV-MPC against the baseline on seeded trials: results.json, table.md, figures.")
compare_app = _verb("compare", "SV-MPC against the baseline and safety filters, under disturbance.")
stress_app = _verb("stress", "Adversarial task suites: untrusted tasks against the safety constraints.")
sweep_app = _verb("sweep", "The study over a grid of horizons, disturbance bounds and model mismatch.")
bench_app = typer.Typer(help="Benchmarks (print measured figures): svmpc bench NAME [--scenario F].",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@app.command("dubins", rich_help_panel=PAPER_PANEL)
def dubins_alias() -> None:  # pragma: no cover  (svmpc.cli.command_shape.RootGroup routes it to the study)
    """The paper's Table I: svmpc study dubins (the shipped scenario dubins, 100 trials, horizons 10, 20, 40)."""
    raise AssertionError("svmpc dubins is routed to svmpc study dubins")


@app.command("kuka", rich_help_panel=PAPER_PANEL)
def kuka_alias() -> None:  # pragma: no cover  (svmpc.cli.command_shape.RootGroup routes it to the study)
    """The paper's arm study (Figure 2's task): svmpc study kuka (the iiwa, whole body; kuka-paper: end effector only)."""
    raise AssertionError("svmpc kuka is routed to svmpc study kuka")
