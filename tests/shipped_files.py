"""Scenarios as test files: the shipped ones with a coarse value grid (fast to solve), and tiny ones."""

import functools
import tempfile
from pathlib import Path

from svmpc.scenarios.shipped import shipped_path

COARSE_SHAPE = (31, 31, 31, 15)

REPO_ROOT = Path(__file__).resolve().parents[1]  # the repository (tests/ sits at its top)


def coarse_scenario_file(folder: Path, name: str = "dubins", shape=COARSE_SHAPE) -> Path:
    """The shipped scenario ``name`` written to ``folder`` with a coarse value grid: its path."""
    text = shipped_path(name).read_text()
    start = text.index("shape = [", text.index("[value_grid]"))
    end = text.index("]", start) + 1
    text = text[:start] + f"shape = [{', '.join(str(n) for n in shape)}]" + text[end:]
    text = text.replace(f'name = "{name}"', f'name = "{name}-coarse-test"', 1)
    path = folder / f"{name}-coarse.toml"
    path.write_text(text)
    return path


def _tiny_text(example: str, shape: tuple[str, str], duration: tuple[str, str], replacements: dict) -> str:
    """examples/``example`` with its value grid ``shape`` and task ``duration`` replaced (old, new), then the
    ``old=new`` text ``replacements`` (each must occur)."""
    text = (REPO_ROOT / "examples" / example).read_text()
    for old, new in (shape, duration, *replacements.items()):
        assert old in text, old
        text = text.replace(old, new)
    return text


def tiny_gusts_text(**replacements: str) -> str:
    """examples/dubins4d_gusts.toml on a 17x17x12x6 grid and a 0.3 s task, with ``old=new`` text replacements
    (each must occur): a disturbed scenario whose value and study take seconds."""
    return _tiny_text("dubins4d_gusts.toml", ("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]"),
                      ("duration = 6.0", "duration = 0.3"), replacements)


TINY_UNICYCLE = """name = "tiny"
[system]
kind = "unicycle3d"
[arena]
x_min = -2.0
x_max = 2.0
y_min = -2.0
y_max = 2.0
[[obstacles]]
kind = "disc"
center = [0.0, 0.0]
radius = 0.3
[task]
goal = [1.5, 0.0]
duration = 2.0
time_step = 0.01
[value_grid]
shape = [9, 9, 8]
padding = 0.5
tolerance = 1e-2
max_time = 2.0
check_interval = 0.5
"""


def tiny_unicycle_text(**replacements: str) -> str:
    """A unicycle3d scenario (one disc in a 4 m square, a 9x9x8 grid) with ``old=new`` text replacements (each
    must occur): a planar file that parses at once and whose value takes about a second."""
    text = TINY_UNICYCLE
    for old, new in replacements.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@functools.lru_cache(maxsize=1)
def iiwa_point_file() -> Path:
    """svmpc/config/scenarios/kuka.toml with the paper's body, the end-effector point only: the cheapest arm
    (one sphere), written once per test process."""
    text = (REPO_ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml").read_text()
    whole = 'mode = "default"                   # spheres fitted to every moving link\'s collision mesh\nmax_spheres = 32'
    assert whole in text
    path = Path(tempfile.mkdtemp(prefix="svmpc-iiwa-point-")) / "iiwa_point.toml"
    path.write_text(text.replace(whole, 'mode = "end-effector"').replace('name = "kuka"',
                                                                      'name = "iiwa-point"'))
    return path


def tiny_pursuit_text(**replacements: str) -> str:
    """examples/dubins4d_pursuit.toml on a 21x21x12x6 grid and a 1 s task, with ``old=new`` text replacements
    (each must occur): a planar scenario with a moving agent whose value and study take seconds."""
    return _tiny_text("dubins4d_pursuit.toml", ("shape = [61, 61, 32, 11]", "shape = [21, 21, 12, 6]"),
                      ("duration = 6.0", "duration = 1.0"), replacements)


def tiny_pursuit_scenario(text: str | None = None):  # -> Scenario
    """The scenario of ``text`` (default :func:`tiny_pursuit_text`), parsed as a file's."""
    from svmpc.config.input_files import parse_toml_text
    from svmpc.errors import ConfigError
    from svmpc.scenarios.scenario_file import parse_scenario

    text = tiny_pursuit_text() if text is None else text
    return parse_scenario(parse_toml_text(text, "pursuit.toml", ConfigError), "pursuit.toml")


def arm_file(name: str) -> Path:
    """The arm scenario file ``name``: a shipped one (``kuka``, ``kuka-paper``) or examples/arms/NAME.toml."""
    from svmpc.scenarios.shipped import SHIPPED

    return shipped_path(name) if name in SHIPPED else REPO_ROOT / "examples" / "arms" / f"{name}.toml"
