"""``svmpc verify --scenario F --deterministic``: the deterministic check beside the scenario approach."""

from cli_runner import svmpc_in_process
from shipped_files import REPO_ROOT, tiny_unicycle_text

FMOD_SYSTEM = '''import math
import jax.numpy as jnp
import svmpc


def make_system():
    return svmpc.JaxControlAffineSystem(
        name="fmod-car", state_axes=(svmpc.StateAxis("px", -5, 5), svmpc.StateAxis("py", -5, 5),
                                     svmpc.StateAxis("theta", -math.pi, math.pi, periodic=True)),
        control_names=("turn_rate",), control_lower=(-1.0,), control_upper=(1.0,),
        drift=lambda x: jnp.stack([jnp.cos(x[2]), jnp.fmod(x[1], 1.0), 0.0 * x[2]]),
        control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]), heading_axis=2)
'''


def _verify(tmp_path, *extra):
    return svmpc_in_process("verify", "--scenario", tmp_path / "tiny.toml", "--value", tmp_path / "v.npz",
                            "--eps", "0.5", "--beta", "0.4", "--levels", "0,0.3", *extra, cwd=tmp_path)


def test_the_deterministic_check_reports_beside_the_scenario_certificate(tmp_path):
    text = (REPO_ROOT / "examples" / "dubins4d.toml").read_text()
    text = text.replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    text = text.replace("duration = 6.0", "duration = 0.2")
    (tmp_path / "tiny.toml").write_text(text)
    assert svmpc_in_process("value", "--scenario", "tiny.toml", "--out", "v.npz", cwd=tmp_path).returncode == 0
    done = _verify(tmp_path, "--deterministic", "--det-substeps", "2")
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "deterministic check:" in out and "level 0:" in out and "deterministic certificate:" in out
    assert "certified levels: scenario approach delta = " in out and "deterministic delta_det = " in out
    from svmpc.safety.deterministic_certificate import deterministic_certificate_of
    from svmpc.safety.grid_certificate import certificate_of
    from svmpc.safety.scenario_value import load_value
    from svmpc.scenarios import load_scenario

    vf = load_value(tmp_path / "v.npz", load_scenario(tmp_path / "tiny.toml"))
    scenario, checked = certificate_of(vf), deterministic_certificate_of(vf)
    assert scenario is not None and checked is not None  # both records, the old one unchanged in form
    assert checked.substeps == 2 and checked.time_step == 0.01 and checked.grid_shape == [17, 17, 12, 6]
    assert [row["level"] for row in checked.levels_tried] == [0.0, 0.3]
    # a car that cannot stop at once: no union of cells is invariant (docs/verification.md)
    assert checked.level is None and "none" in out
    plain = _verify(tmp_path)  # without the flag: the scenario approach alone, as before
    assert plain.returncode == 0 and "deterministic certificate:" not in plain.stdout


def test_bad_deterministic_input_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "tiny.toml").write_text(tiny_unicycle_text())
    (tmp_path / "fmod_car.py").write_text(FMOD_SYSTEM)
    fmod = tiny_unicycle_text(**{'kind = "unicycle3d"': 'python = "fmod_car.py:make_system"'})
    (tmp_path / "fmod.toml").write_text(fmod)
    cases = [
        (("--scenario", "tiny.toml", "--deterministic", "--det-substeps", "0"), "--det-substeps"),
        (("--scenario", "tiny.toml", "--deterministic", "--det-substeps", "65"), "--det-substeps"),
        (("--scenario", "tiny.toml", "--deterministic", "--det-substeps", "two"), "--det-substeps"),
        (("--scenario", "fmod.toml", "--deterministic"), "cannot bound the dynamics"),
    ]
    for args, message in cases:
        done = svmpc_in_process("verify", *args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stderr)
        assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert "Traceback" not in done.stderr
    assert not (tmp_path / "cache").exists()  # refused before any value was computed
