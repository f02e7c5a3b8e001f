"""The ``svmpc`` command line: one sub-command module per study."""

from svmpc.cli.app import main

__all__ = ["main"]
