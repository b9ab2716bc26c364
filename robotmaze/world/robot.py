"""Robot files: find them, check them against the robot contract, read their parameters.

The contract (models/robots/README.md) is what makes robots swappable: a file that
passes `check_robot` works with the task, the tutor and the ESN without a code change,
because everything they need (wheel radius, track width, sensor angles and ranges) is
read here from the compiled model, never from a side table.

A robot file is read once, by `parse` (PyMJCF, what the task attaches to the arena), and
the contract is checked on that parse compiled, alone and on the free joint the arena gives
it: what `check-robot` accepts, `rollout` runs.

Robot files come from users and from the internet, so a robot file reads only files in its
own folder: every file it names (`<include>`, meshes, textures, height fields, the
compiler's asset folders) must lie inside the folder of the robot file once symlinks are
resolved, and be named by a relative path. Anything else is refused before PyMJCF or
MuJoCo open it.
"""

from __future__ import annotations

import dataclasses
import os
import re
import stat
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from robotmaze.errors import UsageError, abbreviate, first_line
from robotmaze.world.geometry import rotation_matrix
from robotmaze.world.model_files import FAMILY_PREFIX
from robotmaze.world.model_files import MODELS_DIR as MODELS_DIR
from robotmaze.world.model_files import ROBOTS_DIR as ROBOTS_DIR
from robotmaze.world.model_files import shipped_robots as shipped_robots

DEFAULT_ROBOT = "reference"
# Bounds checked before a robot file is parsed in full: the shipped robots are about 5 kB
# and 60 elements, so these leave room for far richer robots while refusing files that
# would take minutes and gigabytes to compile (100k geoms: 27 s, 538 MB).
MAX_ROBOT_FILE_BYTES = 1_000_000
MAX_ROBOT_ELEMENTS = 5_000
# A number token that is NaN or infinite, as float() would read it.
_NON_FINITE = re.compile(r"(?<![\w.])[-+]?(nan|inf|infinity)(?![\w.])", re.IGNORECASE)
# MJCF attributes that name a file or a folder MuJoCo or PyMJCF would open: `file` (of
# <include>, <mesh>, <texture>, <hfield>, <skin>, <model>), a cube texture's six faces and
# the <compiler>'s asset folders.
_PATH_ATTRIBUTES = frozenset(
    ("file", "fileleft", "fileright", "fileup", "filedown", "filefront", "fileback",
     "meshdir", "texturedir", "assetdir")
)  # fmt: skip
_FOLDER_ATTRIBUTES = ("meshdir", "texturedir", "assetdir")
MAX_INCLUDE_DEPTH = 8  # <include> inside an included file, and so on.

CHASSIS = "chassis"
WHEEL_ACTUATORS = ("left_wheel", "right_wheel")
NUM_RANGEFINDERS = 8
# cos(45 deg): how closely wheel axes and rays must follow their nominal directions.
_MIN_AXIS_ALIGNMENT = 0.7
_WHEEL_GEOM_TYPES = (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_SPHERE))


class RobotContractError(UsageError):
    """A robot file that cannot be used: missing, broken, or breaking the contract."""


def resolve(robot: str | os.PathLike | None) -> Path:
    """Turns a robot argument (None, a shipped robot's name, `family:SEED` for a body of
    the generated family, or a path) into a file path.

    Raises:
      RobotContractError: when the name is unknown or the file does not exist.
    """
    if robot is None:
        robot = DEFAULT_ROBOT
    shipped = shipped_robots()
    if isinstance(robot, str) and robot in shipped:
        return shipped[robot]
    if isinstance(robot, str) and robot.startswith(FAMILY_PREFIX):
        from robotmaze.world import robot_family  # It compiles robots with this module.

        return robot_family.family_path(robot)
    path = Path(robot)
    names = ", ".join(shipped)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        what = "is a symbolic link to a missing file" if path.is_symlink() else "not found"
        raise RobotContractError(
            f"robot file {what}: {path} (give a path to an MJCF file or one of: {names})"
        ) from None
    except OSError as error:
        raise RobotContractError(f"robot file {path} cannot be read: {error.strerror}") from None
    if stat.S_ISDIR(mode):
        raise RobotContractError(
            f"robot file {path} is a directory: give the MJCF (.xml) file inside it, or one "
            f"of: {names}"
        )
    if not stat.S_ISREG(mode):
        what = "a symbolic link to a special file" if path.is_symlink() else "a special file"
        raise RobotContractError(
            f"robot file {path} is {what} (device, FIFO or socket), not an MJCF file: give "
            "the path of a robot's .xml file"
        )
    return path


@dataclasses.dataclass(frozen=True)
class RobotParams:
    """What the controllers need to know about a robot, read from its compiled model.

    Attributes:
      name: the MJCF model name (also its namespace once attached to the arena).
      path: the robot file.
      wheel_radius: driven-wheel radius [m] (mean of the two wheels).
      track_width: distance between the two driven wheels' centres [m].
      mass: total mass of the robot [kg].
      sensor_angles: (8,) direction of each rangefinder in the chassis frame [rad],
        measured from the chassis +x axis, counter-clockwise positive.
      sensor_cutoffs: (8,) range of each rangefinder [m].
      sensor_heights: (8,) mounting height above the floor [m].
      wheel_ctrlrange: (2, 2) [low, high] wheel angular velocity command [rad/s], left
        then right.
    """

    name: str
    path: Path
    wheel_radius: float
    track_width: float
    mass: float
    sensor_angles: np.ndarray
    sensor_cutoffs: np.ndarray
    sensor_heights: np.ndarray
    wheel_ctrlrange: np.ndarray


def _fail(path: Path, message: str) -> RobotContractError:
    return RobotContractError(f"robot file {path}: {message}")


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int) -> str:
    return mujoco.mj_id2name(model, obj, index) or f"#{index}"


def _inside(folder: Path, path: Path) -> bool:
    return path == folder or folder in path.parents


def _check_reference(
    robot: Path, folder: Path, bases: list[Path], tag: str, name: str, value: str
) -> None:
    """Refuses a file or folder name that is absolute or leads out of `folder` (resolved
    against each of `bases`: the robot's folder and the compiler's asset folders)."""
    where = f"<{tag} {name}={abbreviate(value)}>"
    if os.path.isabs(value) or value.startswith("~"):
        raise _fail(
            robot,
            f"{where} is an absolute path; a robot file reads only files in its own "
            f"folder ({folder}): give a path relative to it",
        )
    for base in bases:
        target = Path(os.path.realpath(base / value))
        if not _inside(folder, target):
            raise _fail(
                robot,
                f"{where} leads out of the robot's folder ({folder}, through '..' or a "
                "symbolic link); a robot file reads only files inside its own folder",
            )


def _scan(robot: Path, path: Path, folder: Path, bases: list[Path], count: int, depth: int) -> int:
    """Scans one file of a robot (the robot file or one it includes); returns the element
    count so far. Checks element count, finite numbers and file references, and scans
    included files in turn."""
    try:
        for _, element in ElementTree.iterparse(path, events=("start",)):
            count += 1
            if count > MAX_ROBOT_ELEMENTS:
                raise _fail(
                    robot, f"has more than {MAX_ROBOT_ELEMENTS:,} XML elements: too large a robot"
                )
            for name, value in element.attrib.items():
                if _NON_FINITE.search(value):
                    raise _fail(
                        robot,
                        f"<{element.tag} {name}={abbreviate(value)}> is not a finite number; "
                        "give finite values",
                    )
                if name in _PATH_ATTRIBUTES:
                    _check_reference(robot, folder, bases, element.tag, name, value)
                    if name in _FOLDER_ATTRIBUTES:
                        bases.append(Path(os.path.realpath(folder / value)))
            if element.tag == "include" and "file" in element.attrib:
                if depth >= MAX_INCLUDE_DEPTH:
                    raise _fail(robot, f"nests <include> more than {MAX_INCLUDE_DEPTH} deep")
                included = Path(os.path.realpath(folder / element.attrib["file"]))
                if not included.is_file():
                    raise _fail(
                        robot,
                        f"<include file={abbreviate(element.attrib['file'])}> is not a "
                        "file in the robot's folder",
                    )
                nested = [*bases, included.parent]  # Its own folder, should PyMJCF use it.
                count = _scan(robot, included, folder, nested, count, depth + 1)
    except ElementTree.ParseError as error:
        which = "" if path == robot else f" (in the included {path.name})"
        raise _fail(robot, f"is not well-formed XML{which}: {first_line(error)}") from None
    except (OSError, UnicodeError) as error:
        raise _fail(robot, f"cannot be read: {first_line(error)}") from None
    return count


def _prescan(path: Path) -> None:
    """A cheap pass over the XML, before PyMJCF: bounds the element count, refuses
    attributes holding NaN or infinities (MuJoCo would accept most of them) and file
    names that lead out of the robot's folder, following `<include>`s."""
    folder = Path(os.path.realpath(path.parent))
    _scan(path, path, folder, [folder], 0, 0)


def parse(path: str | os.PathLike) -> mjcf.RootElement:
    """Reads a robot file with PyMJCF, after bounding its size and element count.

    The one parse of a robot file: `check_robot` compiles it to check the contract, the
    task attaches it to the arena (`task.compose`).

    Raises:
      RobotContractError: when the file is too large, not XML, or PyMJCF refuses it.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_ROBOT_FILE_BYTES:
        raise _fail(
            path, f"is {size:,} bytes, more than the {MAX_ROBOT_FILE_BYTES:,} a robot may have"
        )
    _prescan(path)
    try:
        return mjcf.from_path(str(path))
    except Exception as error:  # PyMJCF raises many types; all mean "cannot read".
        raise _fail(path, f"PyMJCF cannot read it: {first_line(error)}") from None


def compile_reason(error: BaseException) -> str:
    """MuJoCo's own reason in a compile error, without PyMJCF's advice to "run again with
    --pymjcf_debug" (a flag of PyMJCF's test programs, not of robotmaze) or the "Error: "
    prefix."""
    lines = [line for line in str(error).splitlines() if "pymjcf_debug" not in line]
    lines = [line.strip() for line in lines if line.strip()]
    return lines[0].removeprefix("Error: ") if lines else type(error).__name__


def _spec(path: Path, robot_model: mjcf.RootElement) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_string(
            robot_model.to_xml_string(), assets=robot_model.get_assets()
        )
    except ValueError as error:  # MuJoCo reports XML errors as ValueError.
        raise _fail(path, f"does not compile as MJCF: {compile_reason(error)}") from None
    except Exception as error:  # PyMJCF's serialisation: its many error types.
        raise _fail(path, f"PyMJCF cannot write it out: {first_line(error)}") from None


def _compile(path: Path, robot_model: mjcf.RootElement) -> mujoco.MjModel:
    """The robot file compiled on its own (the model its parameters are read from)."""
    try:
        return _spec(path, robot_model).compile()
    except ValueError as error:  # MuJoCo's compile errors.
        raise _fail(path, f"does not compile as MJCF: {compile_reason(error)}") from None


def _check_moving(path: Path, robot_model: mjcf.RootElement) -> None:
    """Compiles the robot with the free joint the arena gives its chassis (`task.compose`):
    a moving body needs mass and inertia, which a fixed one does not."""
    spec = _spec(path, robot_model)
    spec.body(CHASSIS).add_freejoint()
    try:
        spec.compile()
    except ValueError as error:
        raise _fail(
            path,
            f"does not compile as a moving robot (on the arena's free joint): "
            f"{compile_reason(error)}",
        ) from None


# Model arrays that must hold finite numbers (MuJoCo accepts "nan" in most attributes).
_FINITE_FIELDS = (
    "body_pos", "body_quat", "body_mass", "body_inertia", "body_subtreemass", "jnt_axis",
    "jnt_pos", "dof_damping", "dof_armature", "geom_size", "geom_pos", "geom_quat",
    "geom_friction", "site_pos", "site_quat", "sensor_cutoff", "actuator_ctrlrange",
    "actuator_gainprm", "actuator_biasprm", "actuator_gear",
)  # fmt: skip


def _check_finite(path: Path, model: mujoco.MjModel) -> None:
    for field in _FINITE_FIELDS:
        if not np.all(np.isfinite(getattr(model, field))):
            raise _fail(path, f"has a value that is not a finite number in {field}")
    if not model.body_subtreemass[0] > 0:
        raise _fail(path, "has no positive mass")


def check_robot(robot: str | os.PathLike | None) -> RobotParams:
    """Checks a robot file against the contract and reads its parameters.

    Args:
      robot: a shipped robot's name, a path to an MJCF file, or None for the default.

    Returns:
      The robot's parameters, read from the file compiled on its own.

    Raises:
      RobotContractError: with one line naming the first thing that is wrong.
    """
    path = resolve(robot)
    robot_model = parse(path)
    model = _compile(path, robot_model)
    _check_finite(path, model)
    chassis = _check_chassis(path, model)
    _check_moving(path, robot_model)
    wheels = [_check_wheel(path, model, chassis, name) for name in WHEEL_ACTUATORS]
    rangefinders, angles, heights = _check_rangefinders(path, model, chassis)
    return _read_params(path, model, chassis, wheels, rangefinders, angles, heights)


def _check_chassis(path: Path, model: mujoco.MjModel) -> int:
    """The chassis body's id, after checking there is no free joint and one top-level body."""
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if free:
        joint = _name(model, mujoco.mjtObj.mjOBJ_JOINT, free[0])
        raise _fail(path, f"has a free joint ({joint}); remove it, the arena adds one")

    roots = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    root_names = [_name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in roots]
    if root_names != [CHASSIS]:
        raise _fail(path, f"needs exactly one top-level body named '{CHASSIS}', found {root_names}")
    return roots[0]


def _check_wheel_actuator(path: Path, model: mujoco.MjModel, actuator_name: str) -> int:
    """The hinge joint a wheel actuator drives, after checking it is a limited <velocity>."""
    actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_name)
    if actuator < 0:
        raise _fail(path, f"has no actuator named '{actuator_name}'")
    is_velocity = (
        model.actuator_gaintype[actuator] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[actuator] == mujoco.mjtBias.mjBIAS_AFFINE
        and model.actuator_biasprm[actuator, 1] == 0
        and model.actuator_biasprm[actuator, 2] < 0
    )
    if not is_velocity:
        raise _fail(path, f"actuator '{actuator_name}' is not a <velocity> actuator")
    joint = model.actuator_trnid[actuator, 0]
    if (
        model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_JOINT
        or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_HINGE
    ):
        raise _fail(path, f"actuator '{actuator_name}' must drive a hinge joint")
    if not model.actuator_ctrllimited[actuator]:
        raise _fail(path, f"actuator '{actuator_name}' needs a ctrlrange [rad/s]")
    return joint


def _check_wheel(
    path: Path, model: mujoco.MjModel, chassis: int, actuator_name: str
) -> tuple[float, np.ndarray]:
    """One wheel's radius [m] and position on the chassis, after checking its body and axis."""
    joint = _check_wheel_actuator(path, model, actuator_name)
    wheel = model.jnt_bodyid[joint]
    if model.body_parentid[wheel] != chassis:
        raise _fail(path, f"wheel of '{actuator_name}' must be a child body of '{CHASSIS}'")
    axis = rotation_matrix(model.body_quat[wheel]) @ model.jnt_axis[joint]
    if axis[1] < _MIN_AXIS_ALIGNMENT:
        raise _fail(
            path,
            f"joint of '{actuator_name}' must turn about the chassis +y axis "
            "(so that a positive speed rolls the robot forward)",
        )
    geoms = [
        g
        for g in range(
            model.body_geomadr[wheel], model.body_geomadr[wheel] + model.body_geomnum[wheel]
        )
        if int(model.geom_type[g]) in _WHEEL_GEOM_TYPES
        and model.geom_contype[g] | model.geom_conaffinity[g]
    ]
    if not geoms:
        raise _fail(path, f"wheel of '{actuator_name}' has no colliding cylinder or sphere")
    return float(model.geom_size[geoms[0], 0]), model.body_pos[wheel].copy()


def _check_rangefinders(
    path: Path, model: mujoco.MjModel, chassis: int
) -> tuple[list[int], list[float], list[float]]:
    """The rangefinder sensor ids, ray angles [rad] and heights [m], checked right to left."""
    rangefinders = [
        s
        for s in range(model.nsensor)
        if model.sensor_type[s] == mujoco.mjtSensor.mjSENS_RANGEFINDER
    ]
    if len(rangefinders) != NUM_RANGEFINDERS:
        raise _fail(path, f"needs {NUM_RANGEFINDERS} rangefinders, found {len(rangefinders)}")
    angles, heights = [], []
    for sensor in rangefinders:
        sensor_name = _name(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor)
        if model.sensor_objtype[sensor] != mujoco.mjtObj.mjOBJ_SITE:
            raise _fail(path, f"rangefinder '{sensor_name}' must be attached to a site")
        site = model.sensor_objid[sensor]
        if model.site_bodyid[site] != chassis:
            raise _fail(path, f"rangefinder '{sensor_name}' must sit on the '{CHASSIS}' body")
        if not model.sensor_cutoff[sensor] > 0:
            raise _fail(path, f"rangefinder '{sensor_name}' needs a positive cutoff [m]")
        ray = rotation_matrix(model.site_quat[site])[:, 2]  # Rangefinders look along site +z.
        if abs(ray[2]) > 1 - _MIN_AXIS_ALIGNMENT:
            raise _fail(path, f"rangefinder '{sensor_name}' must look sideways, not up or down")
        angles.append(float(np.arctan2(ray[1], ray[0])))
        heights.append(float(model.site_pos[site, 2]))
    if np.any(np.diff(angles) <= 0):
        raise _fail(path, "rangefinders must be ordered from the rightmost to the leftmost")
    return rangefinders, angles, heights


def _read_params(
    path: Path,
    model: mujoco.MjModel,
    chassis: int,
    wheels: list[tuple[float, np.ndarray]],
    rangefinders: list[int],
    angles: list[float],
    heights: list[float],
) -> RobotParams:
    """The robot's parameters from its checked parts (wheels as radius, position pairs)."""
    radii = [radius for radius, _ in wheels]
    wheel_pos = [position for _, position in wheels]
    actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WHEEL_ACTUATORS]
    return RobotParams(
        name=model.names.split(b"\0", 1)[0].decode(errors="replace") or path.stem,
        path=path,
        wheel_radius=float(np.mean(radii)),
        track_width=float(np.linalg.norm(wheel_pos[0] - wheel_pos[1])),
        mass=float(model.body_subtreemass[chassis]),
        sensor_angles=np.array(angles),
        sensor_cutoffs=model.sensor_cutoff[rangefinders].copy(),
        sensor_heights=np.array(heights),
        wheel_ctrlrange=model.actuator_ctrlrange[actuators].copy(),
    )
