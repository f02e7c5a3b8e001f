"""Root of the ``svmpc`` command line: the verbs, each ``svmpc VERB [SYSTEM | --scenario F]``.

The verbs are defined in :mod:`svmpc.cli.verbs` (:mod:`svmpc.cli.command_shape` routes
``--scenario F`` by F's kind); each study registers its commands on them from its own module (``scenario_commands``,
``kuka_commands``, ``bench_commands``...).  User errors (:class:`~svmpc.errors.SvmpcError`) are
printed as one line on stderr with exit status 2, never as a traceback.
"""

from __future__ import annotations

import sys

import typer

from svmpc.cli.verbs import app
from svmpc.errors import SvmpcError

def _register_commands() -> None:
    """Import every command module (each registers its commands on the verbs)."""
    from svmpc.cli import scenario_commands  # noqa: F401  (registers on import: the order of the help)
    from svmpc.cli import bench_commands  # noqa: F401
    from svmpc.cli import verify_commands  # noqa: F401
    from svmpc.cli import stress_commands  # noqa: F401
    from svmpc.cli import compare_commands  # noqa: F401
    from svmpc.cli import sweep_commands  # noqa: F401
    from svmpc.cli import doctor_commands  # noqa: F401
    from svmpc.cli import arm_commands  # noqa: F401
    from svmpc.cli import arm_value_commands  # noqa: F401  (svmpc verify/value --scenario ARMFILE)
    from svmpc.cli import arm_run_commands  # noqa: F401  (svmpc run --scenario ARM)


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
