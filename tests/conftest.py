"""Shared fixtures: a coarse-grid Dubins scenario and its converged value function.

The coarse grid keeps the suite fast; it is the same code path as the default
50x50x50x30 grid.  Computed once per test session.

The suite runs the MPC's ``auto`` node backend as ``python`` (``SVMPC_NODE_BACKEND``): translating
each of the suite's hundreds of small problems to C costs more than their short rollouts save
(measured: +6 minutes on a fresh cache).  tests/test_native_nodes.py pins the compiled nodes to the
Python ones, number for number and in closed loop, and runs the CLI on ``auto``.
"""

import dataclasses
import os

import pytest

from svmpc.config import load_dubins_scenario
from svmpc.safety.dubins_value import compute_dubins_value

COARSE_SHAPE = (31, 31, 31, 15)
os.environ.setdefault("SVMPC_NODE_BACKEND", "python")  # inherited by the CLI subprocesses and workers


@pytest.fixture(scope="session")
def coarse_dubins_scenario():
    scenario = load_dubins_scenario()
    grid = dataclasses.replace(scenario.value_grid, shape=COARSE_SHAPE)
    return dataclasses.replace(scenario, value_grid=grid, name="dubins-coarse-test")


@pytest.fixture(scope="session")
def coarse_dubins_value(coarse_dubins_scenario):
    return compute_dubins_value(coarse_dubins_scenario, progress=False)


@pytest.fixture
def svmpc_main(monkeypatch, capsys):
    """Run ``svmpc ARGS`` in this process from ``cwd``: (exit status, stdout, stderr)."""
    import sys

    from svmpc.cli import main

    def run(args: list[str], cwd) -> tuple[int, str, str]:
        monkeypatch.chdir(cwd)
        monkeypatch.setattr(sys, "argv", ["svmpc", *args])
        with pytest.raises(SystemExit) as exit_info:
            main()
        captured = capsys.readouterr()
        return exit_info.value.code, captured.out, captured.err

    return run
