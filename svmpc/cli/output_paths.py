"""Output paths checked before any computation (a run must not fail at its end for want of a place to
write), and a study's result files written at its end."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional

from svmpc.errors import ConfigError


def default_run_dir(name: str) -> Path:
    """``runs/NAME``: a command's default output folder, named after its scenario (safe characters only)."""
    return Path("runs") / "".join(c if c.isalnum() or c in "-_" else "-" for c in name)


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_writable_folder(folder: Path, option: str, target: Path) -> None:
    """``folder`` (existing) must be a directory in which a file can be created (probed)."""
    if not folder.is_dir():
        raise ConfigError(f"{option} {target}: {folder} is a file, not a directory")
    try:
        descriptor, probe = tempfile.mkstemp(prefix=".svmpc-write-probe-", dir=folder)
    except OSError as exc:
        raise ConfigError(f"{option} {target}: cannot write in {folder} ({exc.strerror or type(exc).__name__})") \
            from None
    os.close(descriptor)
    os.unlink(probe)


def check_output_file(path: Path, option: str = "--out") -> Path:
    """A file path that can be written: not a directory, under directories (existing or creatable) we may write."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {path}: is a directory; give a file path (e.g. {path / 'value.npz'})")
    _check_writable_folder(_nearest_existing(path.parent), option, path)
    return path


def check_output_dir(path: Path, option: str = "--out") -> Path:
    """A directory path that exists and is writable, or can be created."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a directory")
    _check_writable_folder(_nearest_existing(path), option, path)
    return path


def write_results(out: Path, results: Any, table: str, draw: Optional[Callable[[Any, Path], Any]] = None,
                  figure: str = "") -> None:
    """OUT/results.json, OUT/table.md and (``draw``) OUT/<figure> drawn from the results; the table and the
    written paths printed."""
    import typer

    from svmpc.studies.study_report import write_results_and_table

    paths = list(write_results_and_table(out, results, table))
    if draw is not None:
        paths.append(out / figure)
        draw(results, paths[-1])
    typer.echo(table)
    typer.echo("wrote " + ", ".join(str(path) for path in paths))
