"""Hostile inputs, one table: each case is a file set and a command line that must exit 2 with one line.

Issue 33 items 6, 7 and 9 and a list of our own (docs/limits.md, "Hostile inputs").  Every case runs
the CLI in this process (the ``svmpc_main`` fixture) from a fresh folder holding the case's files,
and must print exactly one line, ``svmpc: error: ...`` containing the case's key phrase, and exit
with status 2: never a traceback, never a run.  The arm cases fail while the scenario is parsed;
the two that need a planar value share one coarse value computed once.

Not repeated here (tests/integration/test_hardening_inputs.py, test_hardening_cli.py, test_fuzz_inputs.py,
test_arm_scenario.py, test_robot_descriptions.py): planar scenario bytes and sizes, grid and run
lengths, task files, --out paths, option values of the planar and Dubins commands, fuzzed files.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

from svmpc.config import limits
from shipped_files import REPO_ROOT, tiny_unicycle_text

# ---------------------------------------------------------------- inputs


def chain_urdf(joints: int = 3, mass: str = "1.0", inertia: dict[str, str] | None = None, mesh: str = "",
               links: int | None = None, head: str = "") -> str:
    """A serial chain of ``joints`` revolute joints (cylinder links), with one link's values replaced."""
    plain = {"ixx": "0.01", "ixy": "0", "ixz": "0", "iyy": "0.01", "iyz": "0", "izz": "0.01"}

    def inertia_tag(terms: dict[str, str]) -> str:
        return "<inertia " + " ".join(f'{k}="{v}"' for k, v in terms.items()) + "/>"

    parts = [head, '<robot name="chain">']
    for i in range((links if links is not None else joints + 1)):
        geometry = f'<mesh filename="{mesh}"/>' if mesh and i == 1 else '<cylinder radius="0.03" length="0.1"/>'
        parts.append(f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="{mass if i == 1 else 1.0}"/>'
                     f"{inertia_tag({**plain, **(inertia or {})} if i == 1 else plain)}</inertial>"
                     f'<collision><origin xyz="0 0 0.05"/><geometry>{geometry}</geometry></collision></link>')
    for i in range(joints):
        parts.append(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                     '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
                     '<limit lower="-2" upper="2" velocity="2" effort="100"/></joint>')
    parts.append("</robot>")
    return "".join(parts)


def arm_toml(robot: str = 'urdf = "pkg/robot/arm.urdf"', joints: int = 3, lower: str | None = None,
             upper: str | None = None, posture: str | None = None, extra: str = "", task: str = "") -> str:
    """An arm scenario on the chain URDF (or another [robot] line)."""
    lower = lower or "[" + ", ".join(["-3.0"] * joints) + "]"
    upper = upper or "[" + ", ".join(["3.0"] * joints) + "]"
    posture = posture or "[" + ", ".join(["0.1"] * joints) + "]"
    end = f'end_effector = "l{joints}"' if robot.startswith("urdf") else 'end_effector = "tool0"'
    return f"""name = "hostile"
[robot]
{robot}
{end}
[collision]
mode = "end-effector"
[[obstacles]]
type = "sphere"
center = [0.5, 0.0, 0.3]
radius = 0.1
[acceleration]
lower = {lower}
upper = {upper}
[task]
goal = [0.3, 0.3, 0.3]
duration = 0.05
time_step = 0.01
planning_horizon = 5
{task}
[initial_states]
count = 1
seed = 0
posture = {posture}
blocked_path = false
{extra}"""


KUKA_TEXT = (REPO_ROOT / "svmpc/config/scenarios/kuka_paper.toml").read_text()  # the paper's iiwa, an arm file
# The removed [arm] + [cylinder] format of the paper's iiwa (a file of it is refused, with the way to kuka.toml).
OLD_KUKA_FORMAT = """name = "kuka-default"
[arm]
torque_limits = [320.0, 320.0, 176.0, 176.0, 110.0, 40.0]
acceleration_lower = [-3.0, -3.0, -4.0, -4.0, -6.0, -6.0]
acceleration_upper = [3.0, 3.0, 4.0, 4.0, 6.0, 6.0]
[cylinder]
center = [0.52, 0.0]
radius = 0.15
z_min = 0.0
z_max = 1.0
[task]
goal = [0.42, 0.52, 0.55]
duration = 1.0
time_step = 0.01
planning_horizon = 15
"""
UR5 = 'name = "ur5"'
UR5_POSTURE = "[0.0, -1.2, 1.6, -1.97, -1.57, 0.0]"


def planar_toml(radius: float) -> str:
    """The tiny unicycle scenario with a disc of ``radius`` and a loose tolerance (its value converges at once)."""
    return tiny_unicycle_text(**{"radius = 0.3": f"radius = {radius}", "tolerance = 1e-2": "tolerance = 1.0"})


URDF = "pkg/robot/arm.urdf"
STUDY = ["study", "--scenario", "s.toml", "--out", "out"]


@dataclass(frozen=True)
class Case:
    """Files to write (path -> text, bytes, or a function of the folder), the CLI arguments, the key phrase."""

    id: str
    files: dict[str, str | bytes | Callable[[Path], None]]
    args: list[str]
    phrase: str
    needs_value: bool = field(default=False)


def _sparse(size: int) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        with open(path, "wb") as handle:
            handle.truncate(size)
    return write


def _folder(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)


def _with_chain(urdf: str, toml: str | None = None, **extra: str | bytes | Callable[[Path], None]) -> dict:
    return {URDF: urdf, "s.toml": toml if toml is not None else arm_toml(), **extra}


def _padded_urdf(size: int) -> str:
    text = chain_urdf()
    return text.replace("</robot>", "<!--" + "x" * (size - len(text)) + "--></robot>")


ENTITY_HEAD = '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>'
DEEP_TOML = "x = " + "[" * (limits.MAX_NESTING_DEPTH + 8) + "]" * (limits.MAX_NESTING_DEPTH + 8) + "\n"

CASES = [
    # -- item 6: URDF and mesh sizes
    Case("urdf-over-size-limit", _with_chain(_padded_urdf(limits.MAX_URDF_FILE_BYTES + 1)), STUDY,
         f"more than the {limits.MAX_URDF_FILE_BYTES:,} allowed"),
    Case("mesh-over-size-limit", _with_chain(chain_urdf(mesh="meshes/big.stl"),
                                             **{"pkg/robot/meshes/big.stl": _sparse(limits.MAX_MESH_FILE_BYTES + 1)}),
         STUDY, "a mesh file may have"),
    # -- item 7: an acceleration box whose braking path is endless
    Case("tiny-acceleration-bound", _with_chain(chain_urdf(), arm_toml(lower="[-1e-6, -3.0, -3.0]")), STUDY,
         "acceleration.lower[0] = -1e-06 rad/s^2 (joint 'j0')"),
    Case("tiny-upper-bound-shipped-arm", {"s.toml": arm_toml(UR5, 6, upper="[3.0, 3.0, 3.0, 3.0, 3.0, 1e-9]",
                                                             posture=UR5_POSTURE)},
         STUDY, "acceleration.upper[5] = 1e-09"),
    Case("subnormal-acceleration-bound", _with_chain(chain_urdf(), arm_toml(upper="[3.0, 5e-324, 3.0]")), STUDY,
         "a braking path may take"),
    Case("tiny-acceleration-bound-paper-iiwa", {"s.toml": KUKA_TEXT.replace("\nupper = [3.0,", "\nupper = [3e-7,")},
         STUDY, "acceleration.upper[0] = 3e-07 rad/s^2 (joint 'lbr_iiwa_joint_1')"),
    Case("removed-kuka-format", {"s.toml": OLD_KUKA_FORMAT}, STUDY, "the [arm] + [cylinder] format is gone"),
    Case("zero-lower-bound", _with_chain(chain_urdf(), arm_toml(lower="[0.0, -3.0, -3.0]")), STUDY,
         "lower < 0 < upper"),
    Case("negative-upper-bound", _with_chain(chain_urdf(), arm_toml(upper="[3.0, 3.0, -0.5]")), STUDY,
         "lower < 0 < upper"),
    # -- item 9: links, masses, inertias, meshes named
    Case("too-many-links", _with_chain(chain_urdf(joints=0, links=limits.MAX_URDF_LINKS + 1)), STUDY,
         f"{limits.MAX_URDF_LINKS + 1:,} links, more than"),
    Case("too-many-controlled-joints",
         _with_chain(chain_urdf(joints=limits.MAX_ARM_JOINTS + 8), arm_toml(joints=limits.MAX_ARM_JOINTS + 8)),
         STUDY, f"{limits.MAX_ARM_JOINTS + 8} controlled joints, more than"),
    Case("mass-nan", _with_chain(chain_urdf(mass="nan")), STUDY, "link 'l1' has mass nan"),
    Case("mass-inf", _with_chain(chain_urdf(mass="inf")), STUDY, "link 'l1' has mass inf"),
    Case("mass-1e308", _with_chain(chain_urdf(mass="1e308")), STUDY, "link 'l1' has mass 1e+308 kg, more than"),
    Case("mass-negative", _with_chain(chain_urdf(mass="-2")), STUDY, "link 'l1' has mass -2.0"),
    Case("mass-not-a-number", _with_chain(chain_urdf(mass="heavy")), STUDY, "is not a number"),
    Case("inertia-negative", _with_chain(chain_urdf(inertia={"ixx": "-1"})), STUDY, "not positive semi-definite"),
    Case("inertia-off-diagonal-too-big", _with_chain(chain_urdf(inertia={"ixy": "0.5"})), STUDY,
         "not positive semi-definite"),
    Case("inertia-nan", _with_chain(chain_urdf(inertia={"izz": "nan"})), STUDY, "inertia izz = nan"),
    Case("inertia-1e300", _with_chain(chain_urdf(inertia={"iyy": "1e300"})), STUDY, "kg m^2, beyond"),
    Case("mesh-outside-package", _with_chain(chain_urdf(mesh="../../outside/m.stl"),
                                             **{"outside/m.stl": "solid x\nendsolid x\n"}),
         STUDY, "mesh '../../outside/m.stl' resolves to"),
    Case("mesh-absolute-outside-package", _with_chain(chain_urdf(mesh="/etc/hostname")), STUDY,
         "outside the robot's package root"),
    Case("mesh-symlink-out-of-package",
         _with_chain(chain_urdf(mesh="meshes/link.stl"),
                     **{"outside/m.stl": "solid x\nendsolid x\n",
                        "pkg/robot/meshes/link.stl": lambda p: os.symlink(p.parents[3] / "outside/m.stl", p)}),
         STUDY, "outside the robot's package root"),
    Case("mesh-missing", _with_chain(chain_urdf(mesh="package://robot/meshes/none.stl")), STUDY,
         "mesh 'package://robot/meshes/none.stl' is not found under the package root"),
    Case("mesh-is-a-folder", _with_chain(chain_urdf(mesh="meshes"), **{"pkg/robot/meshes": _folder}), STUDY,
         "not a regular file"),
    Case("mesh-fifo", _with_chain(chain_urdf(mesh="m.stl"), **{"pkg/robot/m.stl": lambda p: os.mkfifo(p)}), STUDY,
         "not a regular file"),
    Case("mesh-url-scheme", _with_chain(chain_urdf(mesh="https://example.com/m.stl")), STUDY,
         "scheme 'https://' is not supported"),
    # -- URDF files of other kinds
    Case("urdf-entity-declarations", _with_chain(chain_urdf(head=ENTITY_HEAD)), STUDY, "entity declarations"),
    Case("urdf-not-xml", _with_chain("robot: {links: []}\n"), STUDY, "not well-formed XML"),
    Case("urdf-empty", _with_chain(""), STUDY, "not well-formed XML"),
    Case("urdf-wrong-root", _with_chain("<sdf><model/></sdf>"), STUDY, "not <robot>"),
    Case("urdf-not-utf8", _with_chain(b'<robot name="caf\xe9"/>'), STUDY, "not UTF-8"),
    Case("urdf-is-a-directory", {"pkg/robot/arm.urdf": _folder, "s.toml": arm_toml()}, STUDY, "is a directory"),
    Case("urdf-missing", {"s.toml": arm_toml()}, STUDY, "URDF not found"),
    # -- arm scenario files
    Case("scenario-unknown-table", _with_chain(chain_urdf(), arm_toml(extra="[planner]\nmodel = 1\n")), STUDY,
         "unknown field(s) planner"),
    Case("scenario-robot-name-not-a-string", {"s.toml": arm_toml("name = 5", 6, posture=UR5_POSTURE)}, STUDY,
         "expected a string"),
    Case("scenario-bounds-not-numbers", _with_chain(chain_urdf(), arm_toml(lower='"fast"')), STUDY,
         "acceleration.lower: expected a list of 3 numbers"),
    Case("scenario-acceleration-nan", _with_chain(chain_urdf(), arm_toml(lower="[nan, -3.0, -3.0]")), STUDY,
         "acceleration.lower[0]: expected a finite number"),
    Case("scenario-posture-nan", _with_chain(chain_urdf(), arm_toml(posture="[nan, 0.1, 0.1]")), STUDY,
         "posture[0]: expected a finite number"),
    Case("scenario-huge-duration", _with_chain(chain_urdf(), arm_toml().replace("duration = 0.05", "duration = 1e308")),
         STUDY, "1e+308 is larger in magnitude than 1e+09"),
    # an arm sweep's findings: a huge vector entry aborted the solver (exit 134) or overflowed a norm; a mover at
    # 1e9 m/s aborted it; huge plant friction or disturbance diverged the rollouts to a misleading error
    Case("obstacle-centre-1e300", _with_chain(chain_urdf(), arm_toml().replace("center = [0.5, 0.0, 0.3]",
                                                                                "center = [1e300, 0.0, 0.3]")),
         STUDY, "obstacles[0].center[0]: 1e+300 is larger in magnitude than 1e+09"),
    Case("goal-1e300", _with_chain(chain_urdf(), arm_toml().replace("goal = [0.3, 0.3, 0.3]", "goal = [1e300, 0.3, 0.3]")),
         STUDY, "task.goal[0]: 1e+300 is larger in magnitude"),
    Case("mover-1e9-m-per-s", _with_chain(chain_urdf(), arm_toml() + '[[movers]]\nname = "p"\nshape = "sphere"\n'
                                          'radius = 0.1\nmax_speed = 1e9\n'
                                          'waypoints = [{time = 0.0, position = [1.0, 1.0, 0.5]}]\n'),
         STUDY, "max_speed 1e+09 m/s is more than 100 m/s"),
    Case("plant-damping-1e6", _with_chain(chain_urdf(), arm_toml()), STUDY + ["--plant-damping", "1e6"],
         "plant damping 1e+06 is more than 10000"),
    Case("compare-disturbance-1e300", _with_chain(chain_urdf(), arm_toml()),
         ["compare", "--scenario", "s.toml", "--out", "out", "--disturbance", "0,1e300"],
         "every bound must be at most 1000"),
    Case("scenario-long-duration", _with_chain(chain_urdf(), arm_toml().replace("duration = 0.05", "duration = 1e8")),
         STUDY, "steps, more than"),
    Case("scenario-huge-integer", _with_chain(chain_urdf(), arm_toml().replace("count = 1", "count = " + "9" * 5000)),
         STUDY, "invalid TOML"),
    Case("scenario-count-too-many", _with_chain(chain_urdf(), arm_toml().replace("count = 1", "count = 1000000000")),
         STUDY, f"{limits.MAX_TRIALS:,}"),
    Case("scenario-seed-out-of-range", _with_chain(chain_urdf(), arm_toml().replace("seed = 0", f"seed = {2**33}")),
         STUDY, "initial_states.seed must be an integer"),
    Case("scenario-horizon-malformed",
         _with_chain(chain_urdf(), arm_toml().replace("planning_horizon = 5", 'planning_horizon = "5,10"')),
         STUDY, "planning_horizon"),
    Case("scenario-deeply-nested", _with_chain(chain_urdf(), DEEP_TOML + arm_toml()), STUDY, "nested too deeply"),
    Case("scenario-not-utf8", {"s.toml": b'name = "caf\xe9"\n[robot]\nname = "ur5"\n'}, STUDY, "not UTF-8"),
    Case("scenario-empty", {"s.toml": ""}, STUDY, "not a scenario file"),
    Case("scenario-is-a-directory", {"s.toml": _folder}, STUDY, "is a directory"),
    # -- command lines
    Case("arm-trials-too-many", {"s.toml": arm_toml(UR5, 6, posture=UR5_POSTURE)},
         STUDY + ["--trials", str(limits.MAX_TRIALS + 1)], f"{limits.MAX_TRIALS:,}"),
    Case("arm-workers-negative", {"s.toml": arm_toml(UR5, 6, posture=UR5_POSTURE)}, STUDY + ["--workers", "-1"],
         "--workers"),
    Case("arm-steps-too-many", {"s.toml": arm_toml(UR5, 6, posture=UR5_POSTURE)},
         STUDY + ["--steps", str(limits.MAX_SIMULATION_STEPS + 1)], "--steps"),
    Case("planar-value-of-another-scenario", {"s.toml": planar_toml(0.4)},
         STUDY + ["--value", "v.npz", "--trials", "1"], "v.npz was made for another scenario", needs_value=True),
    Case("cluster-unreachable", {"s.toml": planar_toml(0.3)},
         STUDY + ["--value", "v.npz", "--trials", "1", "--cluster", "127.0.0.1:1"], "nothing answers at 127.0.0.1:1",
         needs_value=True),
]


@pytest.fixture(scope="module")
def planar_value(tmp_path_factory) -> Path:
    """A coarse value of the planar scenario with radius 0.3 (a loose tolerance: it converges at once)."""
    from svmpc.safety.scenario_value import compute_value
    from svmpc.safety.value_artifact import save_value_function
    from svmpc.scenarios import load_scenario

    folder = tmp_path_factory.mktemp("value")
    (folder / "s.toml").write_text(planar_toml(0.3))
    vf = compute_value(load_scenario(folder / "s.toml"), progress=False)
    return save_value_function(vf, folder / "v.npz")


def _write(folder: Path, files: dict) -> None:
    for name, content in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content(path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def test_the_case_list_is_long_enough() -> None:
    assert len(CASES) >= 30 and len({case.id for case in CASES}) == len(CASES)


def test_the_unmodified_inputs_load(tmp_path, monkeypatch) -> None:
    """The base files of the table are valid: each case's refusal comes from its one change."""
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import arm_collision, build_arm

    _write(tmp_path, _with_chain(chain_urdf(mesh="meshes/link.stl"), **{"pkg/robot/meshes/link.stl": STL}))
    monkeypatch.chdir(tmp_path)
    scenario = load_arm_scenario(tmp_path / "s.toml")
    assert scenario.joint_count == 3
    arm_collision(scenario, build_arm(scenario))
    (tmp_path / "ur5.toml").write_text(arm_toml(UR5, 6, posture=UR5_POSTURE))
    assert load_arm_scenario(tmp_path / "ur5.toml").joint_count == 6
    (tmp_path / "kuka.toml").write_text(KUKA_TEXT)
    assert load_arm_scenario(tmp_path / "kuka.toml").joint_count == 6


STL = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.01 0 0\nvertex 0 0.01 0\nendloop\nendfacet\n" \
      "endsolid t\n"


@pytest.mark.parametrize("case", CASES, ids=[case.id for case in CASES])
def test_hostile_input_is_one_line_and_exit_2(case: Case, tmp_path, svmpc_main, request) -> None:
    _write(tmp_path, case.files)
    if case.needs_value:
        shutil.copy(request.getfixturevalue("planar_value"), tmp_path / "v.npz")
    status, out, err = svmpc_main(case.args, tmp_path)
    assert status == 2, (out, err)
    assert err.startswith("svmpc: error:") and err.count("\n") == 1, err
    assert case.phrase in err, err
    assert "Traceback" not in out + err
    assert not (tmp_path / "out" / "results.json").exists()
