"""Benchmark: per-step MPC solve time (median, p95, p99, max), SV-MPC vs baseline, h = 10, 20, 40.

    python benchmarks/mpc_solve_time.py [--scenario dubins|FILE] [--rollouts N] [--steps N] [--seed S]
        [--model scenario,python,native] [--json PATH]

Same as ``svmpc bench mpc`` (every option passes through; default scenario: the shipped
``dubins``); the implementation is :mod:`svmpc.studies.solve_time`.
"""

from svmpc.cli.app import main as _cli_main


def main() -> None:
    import sys

    sys.argv = ["svmpc", "bench", "mpc", *sys.argv[1:]]
    _cli_main()


if __name__ == "__main__":
    main()
