"""Root of the ``svmpc`` command line.

Each study registers its commands from its own module (``dubins_commands``,
``kuka_commands``...).  User errors (:class:`~svmpc.errors.SvmpcError`) are
printed as one line on stderr with exit status 2, never as a traceback.
"""

from __future__ import annotations

import sys

import typer

from svmpc.errors import SvmpcError

app = typer.Typer(
    name="svmpc",
    help="Safety Value MPC: MPC with a Hamilton-Jacobi safety value function as terminal constraint.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
value_app = typer.Typer(help="Compute safety value functions.", no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks (print measured figures).", no_args_is_help=True)
verify_app = typer.Typer(help="Certify or verify safety value functions (scenario approach).", no_args_is_help=True)
app.add_typer(value_app, name="value")
app.add_typer(bench_app, name="bench")
app.add_typer(verify_app, name="verify")


def _register_commands() -> None:
    from svmpc.cli import dubins_commands  # noqa: F401  (registers on import)
    from svmpc.cli import scenario_commands  # noqa: F401
    from svmpc.cli import verify_commands  # noqa: F401
    from svmpc.cli import stress_commands  # noqa: F401
    from svmpc.cli import robustness_commands  # noqa: F401

    try:
        from svmpc.cli import kuka_commands  # noqa: F401
    except ImportError:  # the arm study is optional until its module exists
        pass
    try:
        from svmpc.cli import learned_commands  # noqa: F401  (svmpc value/verify kuka, --value learned, ...)
    except ImportError:  # the learned value needs jax/optax
        pass


def main() -> None:
    """Console-script entry point."""
    _register_commands()
    try:
        app()
    except SvmpcError as exc:
        print(f"svmpc: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("svmpc: interrupted", file=sys.stderr)
        sys.exit(130)
