"""Shared fixtures: the shipped Dubins scenario on a coarse grid, and its converged value function.

The coarse grid keeps the suite fast; it is the same code path as the default
50x50x50x30 grid.  The coarse scenario is a file (the shipped one with another
``[value_grid] shape``), so worker processes rebuild it like any user's file.
Computed once per test session.

The suite runs the MPC's ``auto`` node backend as ``python`` (``SVMPC_NODE_BACKEND``): translating
each of the suite's hundreds of small problems to C costs more than their short rollouts save
(measured: +6 minutes on a fresh cache).  tests/unit/control/test_native_nodes.py pins the compiled nodes to the
Python ones, number for number and in closed loop, and runs the CLI on ``auto``.
"""

import os

import pytest

from svmpc.safety.scenario_value import compute_value
from svmpc.scenarios import load_scenario
from shipped_files import COARSE_SHAPE, coarse_scenario_file

os.environ.setdefault("SVMPC_NODE_BACKEND", "python")  # inherited by the CLI subprocesses and workers


@pytest.fixture(scope="session")
def coarse_dubins_path(tmp_path_factory):
    return coarse_scenario_file(tmp_path_factory.mktemp("scenarios"))


@pytest.fixture(scope="session")
def coarse_dubins_scenario(coarse_dubins_path):
    return load_scenario(coarse_dubins_path)


@pytest.fixture(scope="session")
def coarse_dubins_value(coarse_dubins_scenario):
    return compute_value(coarse_dubins_scenario, progress=False)


@pytest.fixture
def svmpc_main(monkeypatch, capsys):
    """Run ``svmpc ARGS`` (each made a string) in this process from ``cwd``: (exit status, stdout, stderr)."""
    import sys

    from svmpc.cli import main

    def run(args: list, cwd) -> tuple[int, str, str]:
        monkeypatch.chdir(cwd)
        monkeypatch.setattr(sys, "argv", ["svmpc", *map(str, args)])
        with pytest.raises(SystemExit) as exit_info:
            main()
        captured = capsys.readouterr()
        return exit_info.value.code, captured.out, captured.err

    return run
