"""``svmpc verify --scenario F`` (a planar file, or a shipped name: ``svmpc verify dubins``): certify a grid value."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import verify_app

LEVELS_HELP = "Candidate levels delta, tried in increasing order; the first with no failure is certified."
DEFAULT_EPS, DEFAULT_BETA, DEFAULT_SEED = 0.01, 1e-6, 0  # svmpc verify's defaults, also those of a study's own check
DEFAULT_LEVELS = "0,0.02,0.05,0.1,0.15,0.2,0.3,0.5"


def band_option() -> float:
    """``--band W``: N more states a level from the boundary band {delta <= V < delta + W}; 0: none."""
    from svmpc.safety.grid_certificate import DEFAULT_BAND

    return typer.Option(DEFAULT_BAND, "--band", help="Width of the boundary band {delta <= V < delta + W} from which "
                        "each level draws N more states (0: uniform states only).")


def deterministic_option() -> bool:
    """``--deterministic``: the deterministic check beside the scenario approach."""
    return typer.Option(False, "--deterministic", help="Also run the deterministic check: every grid cell of "
                        "{V >= delta}, sound interval bounds over one control period, failing cells removed to a "
                        "fixpoint; reports delta_det beside the scenario-approach delta.")


def det_substeps_option() -> int:
    """``--det-substeps N``: validated interval substeps per control period."""
    from svmpc.safety.deterministic_certificate import DEFAULT_SUBSTEPS

    return typer.Option(DEFAULT_SUBSTEPS, "--det-substeps", min=1, max=64, help="Validated interval substeps per "
                        "control period in the deterministic check (1-64).")


def parse_levels(text: str, minimum: float | None = 0.0) -> tuple[float, ...]:
    """``--levels``: comma-separated finite numbers (each at least ``minimum`` unless it is None)."""
    import math

    from svmpc.errors import ConfigError

    try:
        levels = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(f"--levels: expected comma-separated numbers, got {text!r}") from None
    if not levels or not all(math.isfinite(v) and (minimum is None or v >= minimum) for v in levels):
        raise ConfigError(f"--levels: expected finite numbers{'' if minimum is None else f' >= {minimum:g}'}, "
                          f"got {text!r}")
    return levels


def _certify(vf, value_path: Path, failure_margin, box, horizon: float, time_step: float, eps: float,
             beta: float, seed: int, levels: str, disturbance=None, state_names=None, band: float = 0.1,
             failure=None, deterministic: bool = False, det_substeps: int = 4, quick: bool = False) -> None:
    from svmpc.cli.output_paths import check_output_file
    from svmpc.config.limits import check_seed
    from svmpc.safety.grid_certificate import CERTIFICATE_KEY, certificate_samples, certify_level
    from svmpc.safety.value_artifact import save_value_function

    check_seed(seed)
    check_output_file(value_path, "--value")  # the certificate is written into it at the end
    chosen = parse_levels(levels)
    against = "" if disturbance is None else ", worst-case rate disturbance"
    n = certificate_samples(eps, beta, None if band == 0 else band)
    typer.echo(f"N = {n} states per level (eps {eps:g}, beta {beta:g}), safe policy on "
               f"the plant{against} for {horizon:g} s, seed {seed}")
    certificate = certify_level(vf, failure_margin, box, horizon, time_step, eps=eps, beta=beta, seed=seed,
                                levels=chosen, log=typer.echo, disturbance=disturbance,
                                state_names=state_names, band=None if band == 0 else band, quick=quick)
    vf.metadata[CERTIFICATE_KEY] = certificate.to_dict()
    typer.echo(certificate.summary())
    if deterministic:
        from svmpc.safety.deterministic_certificate import DETERMINISTIC_KEY, deterministic_certificate

        checked = deterministic_certificate(vf, failure, time_step, det_substeps, chosen, disturbance, state_names,
                                            log=typer.echo, seed=seed)
        vf.metadata[DETERMINISTIC_KEY] = checked.to_dict()
        typer.echo(checked.summary())
        det = "none" if checked.level is None else f"{checked.level:g}"
        typer.echo(f"certified levels: scenario approach delta = {certificate.level:g} (eps {eps:g}, beta "
                   f"{beta:g}); deterministic delta_det = {det} ({checked.wall_time_s:.0f} s, peak memory "
                   f"{checked.peak_memory_mb:.0f} MB)")
    save_value_function(vf, value_path)
    typer.echo(f"wrote the certificate into {value_path}: studies and stress suites using it now draw their "
               f"initial states from {{V >= {certificate.level:g}}} and SV-MPC demands V(x_h) >= "
               f"max(value_margin, {certificate.level:g})")


@verify_app.command("planar", hidden=True)  # reached as 'svmpc verify --scenario F' for a [system] file
def verify_scenario(
    scenario: Path = typer.Option(..., "--scenario", help="Planar scenario TOML (examples/*.toml)."),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    eps: float = typer.Option(DEFAULT_EPS, "--eps", help="Failure-probability bound."),
    beta: float = typer.Option(DEFAULT_BETA, "--beta", help="Confidence parameter (the bound holds with 1 - beta)."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", help="Seed of the sampled states."),
    levels: str = typer.Option(DEFAULT_LEVELS, "--levels", help=LEVELS_HELP),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    band: float = band_option(),
    deterministic: bool = deterministic_option(),
    det_substeps: int = det_substeps_option(),
) -> None:
    """Certify a level of a planar scenario's grid value and write it into the artifact."""
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario

    loaded = load_scenario(scenario)
    if deterministic:  # refuse what the deterministic check cannot bound before any long work
        from svmpc.safety.deterministic_certificate import check_deterministic_inputs

        check_deterministic_inputs(loaded.system, loaded.failure, det_substeps, loaded.task.time_step)
    from svmpc.safety.grid_certificate import certificate_samples

    certificate_samples(eps, beta, None if band == 0 else band)  # refused before the value is computed
    parse_levels(levels)
    vf, path = resolve_value(loaded, value, cache, log=typer.echo)
    _certify_scenario(loaded, vf, path, eps, beta, seed, levels, band, deterministic, det_substeps)


def _certify_scenario(loaded, vf, path: Path, eps: float, beta: float, seed: int, levels: str, band: float,
                      deterministic: bool = False, det_substeps: int = 4, quick: bool = False) -> None:
    _certify(vf, path, loaded.failure.margin_grid, loaded.sampling_box(), loaded.task.duration,
             loaded.task.time_step, eps, beta, seed, levels,
             loaded.disturbance if loaded.robust else None, loaded.system.state_names, band,
             loaded.failure, deterministic, det_substeps, quick)


def certify_option() -> bool:
    """``--certify/--no-certify`` of the verbs that draw starts from a grid value (default: certify)."""
    return typer.Option(True, "--certify/--no-certify",
                        help="Certify an uncertified grid value first.")


def ensure_certified(loaded, vf, path: Path) -> None:
    """Certify ``vf`` (the planar scenario ``loaded``'s value, stored at ``path``) with ``svmpc verify``'s
    defaults unless it is not a grid value or carries a certificate already.  The check is the quick one
    (a level ends at its first failure): the same states and the same certified level as ``verify``."""
    from svmpc.errors import ConvergenceError
    from svmpc.safety.grid_certificate import DEFAULT_BAND, certificate_of
    from svmpc.safety.grid_value_function import GridValueFunction

    if not isinstance(vf, GridValueFunction) or certificate_of(vf) is not None:
        return
    typer.echo("the value carries no certificate: certifying it first, with `svmpc verify`'s defaults "
               "(--no-certify: starts from {V >= 0}, certified by nothing)")
    try:
        _certify_scenario(loaded, vf, path, DEFAULT_EPS, DEFAULT_BETA, DEFAULT_SEED, DEFAULT_LEVELS, DEFAULT_BAND,
                          quick=True)
    except ConvergenceError as exc:
        raise ConvergenceError(f"{exc}; or run with --no-certify (starts from {{V >= 0}}, certified by nothing)"
                               ) from None
