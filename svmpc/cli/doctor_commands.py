"""``svmpc doctor``: versions, the pinned stack, JAX's devices, the cores and the compiled MPC code."""

from __future__ import annotations

import typer

from svmpc.cli.verbs import app


@app.command("doctor")
def doctor() -> None:
    """Print the versions against the pins, whether each imports, JAX's devices and the cores; exit 1 if broken."""
    from svmpc.execution.stack_check import jax_devices, machine_lines, stack_checks

    try:
        from importlib.metadata import version

        typer.echo(f"svmpc {version('svmpc')}")
    except Exception:
        typer.echo("svmpc (not installed as a distribution: pins unknown)")
    for line in machine_lines():
        typer.echo(line)
    checks = stack_checks()
    for check in checks:
        typer.echo(("  " if check.ok else "! ") + check.line())
    backend, devices = jax_devices()
    typer.echo(f"jax backend: {backend}; devices: {', '.join(devices)}")
    if backend == "cpu":
        typer.echo("  (no GPU seen by JAX: the grid solve and the training run on the CPU; docs/scale.md says how "
                   "to install JAX with CUDA)")
    from svmpc.control.native_build import arm_rows_module, cache_directory, interior_point_module, native_available

    typer.echo("native node backend: checking (the first check compiles it, about 15 s)")
    available, why = native_available()
    typer.echo(f"  available (compiled code cached under {cache_directory()})" if available
               else f"  unavailable, the MPC runs its python nodes: {why}")
    typer.echo("compiled arm rows: checking (the first check compiles them, about 20 s)")
    available, why = native_available(arm_rows_module)
    typer.echo("  available" if available else f"  unavailable, the arm MPC runs its python rows: {why}")
    typer.echo("interior-point QP: checking (the first check compiles it, about 40 s)")
    available, why = native_available(interior_point_module)
    typer.echo("  available" if available else f"  unavailable, the MPC runs CSQP's ADMM QP: {why}")
    broken = [c.distribution for c in checks if not c.ok]
    typer.echo("the pinned stack imports cleanly" if not broken else f"PROBLEMS: {', '.join(broken)}")
    if broken:
        raise typer.Exit(1)
