"""``svmpc ARGS`` run in the test process, answered as the subprocess would be.

A CLI subprocess spends seconds importing JAX, pinocchio and Crocoddyl before it parses its first
option; the suite's hundreds of bad-input cases run here instead, through the same ``main()``
(its SystemExit is the exit status, its stdout and stderr are captured). A few tests keep real
subprocesses (tests/cli/test_hardening_cli.py, test_chat_planner_cli_paths.py) to pin the process
itself: the console script, exit statuses, no traceback.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path


def svmpc_in_process(*args: object, cwd: Path | str, env: dict[str, str] | None = None
                     ) -> subprocess.CompletedProcess:
    """Run ``svmpc ARGS`` from ``cwd`` (with ``env`` added to the environment) in this process."""
    from svmpc.cli import main

    argv = ["svmpc", *(str(a) for a in args)]
    out, err = io.StringIO(), io.StringIO()
    saved_cwd, saved_argv = os.getcwd(), sys.argv
    saved_env = {key: os.environ.get(key) for key in (env or {})}
    try:
        os.chdir(cwd)
        sys.argv = argv
        os.environ.update(env or {})
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as exit_info:
                code = exit_info.code if isinstance(exit_info.code, int) else (0 if exit_info.code is None else 1)
    finally:
        os.chdir(saved_cwd)
        sys.argv = saved_argv
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())
