"""Robot files: find them, check them against the robot contract, read their parameters.

The contract (models/robots/README.md) is what makes robots swappable: a file that
passes `check_robot` works with the task, the tutor and the ESN without a code change,
because everything they need (wheel radius, track width, sensor angles and ranges) is
read here from the compiled model, never from a side table.

A robot file is read once, by `parse` (PyMJCF, what the task attaches to the arena), and
the contract is checked on that parse compiled: what `check-robot` accepts, `rollout` runs.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import os
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from robotmaze.errors import UsageError, first_line
from robotmaze.world.geometry import rotation_matrix


def _models_dir() -> Path:
    """The MJCF models: inside the installed package (a wheel ships them as
    `robotmaze/models`), else at the top of the source checkout, where they live."""
    packaged = Path(str(importlib.resources.files("robotmaze"))) / "models"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


MODELS_DIR = _models_dir()
ROBOTS_DIR = MODELS_DIR / "robots"
DEFAULT_ROBOT = "reference"
# Bounds checked before a robot file is parsed in full: the shipped robots are about 5 kB
# and 60 elements, so these leave room for far richer robots while refusing files that
# would take minutes and gigabytes to compile (100k geoms: 27 s, 538 MB).
MAX_ROBOT_FILE_BYTES = 1_000_000
MAX_ROBOT_ELEMENTS = 5_000
# A number token that is NaN or infinite, as float() would read it.
_NON_FINITE = re.compile(r"(?<![\w.])[-+]?(nan|inf|infinity)(?![\w.])", re.IGNORECASE)

CHASSIS = "chassis"
WHEEL_ACTUATORS = ("left_wheel", "right_wheel")
NUM_RANGEFINDERS = 8
# cos(45 deg): how closely wheel axes and rays must follow their nominal directions.
_MIN_AXIS_ALIGNMENT = 0.7
_WHEEL_GEOM_TYPES = (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_SPHERE))


class RobotContractError(UsageError):
    """A robot file that cannot be used: missing, broken, or breaking the contract."""


def shipped_robots() -> dict[str, Path]:
    """Name -> path of every robot file in models/robots/."""
    return {p.stem: p for p in sorted(ROBOTS_DIR.glob("*.xml"))}


def resolve(robot: str | os.PathLike | None) -> Path:
    """Turns a robot argument (None, a shipped robot's name, or a path) into a file path.

    Raises:
      RobotContractError: when the name is unknown or the file does not exist.
    """
    if robot is None:
        robot = DEFAULT_ROBOT
    shipped = shipped_robots()
    if isinstance(robot, str) and robot in shipped:
        return shipped[robot]
    path = Path(robot)
    if not path.is_file():
        names = ", ".join(shipped)
        raise RobotContractError(
            f"robot file not found: {path} (give a path to an MJCF file or one of: {names})"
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


def _prescan(path: Path) -> None:
    """A cheap pass over the XML, before PyMJCF: bounds the element count and refuses
    attributes holding NaN or infinities (MuJoCo would accept most of them)."""
    count = 0
    try:
        for _, element in ElementTree.iterparse(path, events=("start",)):
            count += 1
            if count > MAX_ROBOT_ELEMENTS:
                raise _fail(
                    path, f"has more than {MAX_ROBOT_ELEMENTS:,} XML elements: too large a robot"
                )
            for name, value in element.attrib.items():
                if _NON_FINITE.search(value):
                    raise _fail(
                        path,
                        f"<{element.tag} {name}={value!r}> is not a finite number; "
                        "give finite values",
                    )
    except ElementTree.ParseError as error:
        raise _fail(path, f"is not well-formed XML: {first_line(error)}") from None
    except (OSError, UnicodeError) as error:
        raise _fail(path, f"cannot be read: {first_line(error)}") from None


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


def _compile(path: Path, robot_model: mjcf.RootElement) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_string(
            robot_model.to_xml_string(), assets=robot_model.get_assets()
        )
    except ValueError as error:  # MuJoCo reports XML and compile errors as ValueError.
        raise _fail(path, f"does not compile as MJCF: {first_line(error)}") from None
    except Exception as error:  # PyMJCF's serialisation: its many error types.
        raise _fail(path, f"PyMJCF cannot write it out: {first_line(error)}") from None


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
    model = _compile(path, parse(path))
    _check_finite(path, model)
    chassis = _check_chassis(path, model)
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
