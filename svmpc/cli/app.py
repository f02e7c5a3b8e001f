"""Root of the ``svmpc`` command line: the verbs, each ``svmpc VERB [SYSTEM | --scenario F]``.

The verbs are defined here (:mod:`svmpc.cli.command_shape` routes ``--scenario F`` by F's kind);
each study registers its commands on them from its own module (``dubins_commands``,
``kuka_commands``, ``scenario_commands``...).  User errors (:class:`~svmpc.errors.SvmpcError`) are
printed as one line on stderr with exit status 2, never as a traceback.
"""

from __future__ import annotations

import sys

import typer

from svmpc.cli.command_shape import RootGroup, SystemGroup
from svmpc.errors import SvmpcError

ROOT_HELP = """Safety Value MPC: MPC with a Hamilton-Jacobi safety value function as terminal constraint.

Every verb has one shape: svmpc VERB [SYSTEM | --scenario F] [OPTIONS]. SYSTEM is one of the
paper's scenarios (dubins, kuka); F is a scenario TOML, whose tables give its kind: \\[system]
planar (examples/*.toml), \\[robot] arm (examples/arms/), \\[vehicle] Dubins study, \\[arm] and
\\[cylinder] the paper's iiwa. bench takes a benchmark name first: svmpc bench NAME --scenario F.
svmpc dubins and svmpc kuka are svmpc study dubins and svmpc study kuka."""

SYSTEMS_PANEL = "Systems"  # a verb's built-in systems, in its help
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
verify_app = _verb("verify", "Certify a safety value function's level (scenario approach).")
run_app = _verb("run", "One rollout, or one task, of SV-MPC and of the baseline.")
study_app = _verb("study", "SV-MPC against the baseline on seeded trials: results.json, table.md, figures.")
compare_app = _verb("compare", "SV-MPC against the baseline and safety filters, under disturbance.")
stress_app = _verb("stress", "Adversarial task suites: untrusted tasks against the safety constraints.")
sweep_app = _verb("sweep", "The study over a grid of horizons, disturbance bounds and model mismatch.")
bench_app = typer.Typer(help="Benchmarks (print measured figures): svmpc bench NAME [--scenario F].",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def _register_commands() -> None:
    from svmpc.cli import dubins_commands  # noqa: F401  (registers on import: the order of the help)
    from svmpc.cli import scenario_commands  # noqa: F401
    from svmpc.cli import verify_commands  # noqa: F401
    from svmpc.cli import stress_commands  # noqa: F401
    from svmpc.cli import compare_commands  # noqa: F401
    from svmpc.cli import sweep_commands  # noqa: F401
    from svmpc.cli import doctor_commands  # noqa: F401
    from svmpc.cli import arm_commands  # noqa: F401
    try:
        from svmpc.cli import kuka_commands  # noqa: F401
    except ImportError:  # the arm study is optional until its module exists
        pass
    try:
        from svmpc.cli import learned_commands  # noqa: F401  (svmpc value/verify kuka, --value learned, ...)
    except ImportError:  # the learned value needs jax/optax
        pass


def main() -> None:
    """Console-script entry point: user errors and bad options as one line with exit status 2."""
    from svmpc.cli.interrupts import run_interruptibly

    _register_commands()
    status = run_interruptibly(_run_app)
    sys.exit(status if isinstance(status, int) else 0)


def _run_app() -> object:
    try:
        return app(standalone_mode=False, prog_name="svmpc")
    except SvmpcError as exc:
        print(f"svmpc: error: {_one_line(str(exc))}", file=sys.stderr)
        sys.exit(2)
    except typer.TyperException as exc:  # click's usage errors: a bad option value, an unknown command
        if type(exc).__name__ == "NoArgsIsHelpError":
            exc.show()
            sys.exit(exc.exit_code)
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        command = getattr(getattr(exc, "ctx", None), "command_path", "svmpc")
        print(f"svmpc: error: {_one_line(message)} (see '{command} --help')", file=sys.stderr)
        sys.exit(getattr(exc, "exit_code", 2))
    except typer.Abort:
        print("svmpc: aborted", file=sys.stderr)
        sys.exit(1)


def _one_line(message: str) -> str:
    return " ".join(message.split())
