"""A family of generated robots: contract-following robot files drawn from a seed and ranges.

Three hand-made bodies are a small sample of what users swap in; this module writes as many
as wanted. `make_robot(seed, ranges)` draws every trait of a differential-drive robot from
`numpy.random.default_rng(seed)` inside `Ranges` (chassis shape and size, wheel radius and
track, masses, caster layout and friction, the sensor ring's radius, height, angles and
cut-offs, the wheel actuators' gain, force range and ctrlrange) and writes it as MJCF text
that follows the robot contract (models/robots/README.md). The same seed and ranges give the
same file byte for byte.

What the generator guarantees, beyond the ranges:

- The contract's speed requirement: the ctrlrange is the drawn `ctrlrange_margin` times
  (0.4 m/s + 6 rad/s x track/2) / wheel radius, from the body's own wheels and track.
- The rays leave the robot without crossing its wheels: a draw whose rangefinders see one
  of its own wheels (checked by MuJoCo, the robot compiled alone) is drawn again from the
  same generator, so the family is the ranges' bodies whose rays are clear.
- It stands: with one caster the centre of mass sits between the axle and the caster
  (`SINGLE_CASTER_LOAD_FRACTION` of the way), with two it sits over the axle. A light
  one-caster body on strong wheels can still rear up as it starts (a wheelie, then it
  drives on its chassis' edge), so a one-caster draw whose chassis tilts more than
  `MAX_DRIVING_TILT_DEG` after driving straight on a flat floor (`driving_tilt_deg`,
  MuJoCo with the arena's physics) is drawn again too.

One choice is legal but breaks the contract's advice on purpose, with probability
`dragging_caster_probability`: casters with `friction="0 0 0" condim="1"` and no
`priority`, where the floor's friction wins the contact mixing and the casters drag (a
mistake a user's file can make; the robot still drives, slower).

`read_traits(path)` reads the same traits back from any compiled robot file (a shipped one
too), and `outside(traits, ranges)` names those a robot has outside the ranges.

Every command that takes a robot takes a body of the family by name too: `family:SEED` is
the family's robot `SEED` in the default ranges (`family_path`: generated on first use into
a cache folder, so a worker process, here or on a cluster's machine, makes the same file).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from dm_control import mjcf

from robotmaze.errors import UsageError, check_seed, first_line
from robotmaze.files import atomic_path
from robotmaze.world.model_files import FAMILY_PREFIX
from robotmaze.world.robot import CHASSIS, WHEEL_ACTUATORS, RobotContractError, check_robot

# Where `family_path` writes the generated files: $ROBOTMAZE_CACHE, else the system's
# temporary folder.
CACHE_VARIABLE = "ROBOTMAZE_CACHE"

# The contract's speed requirement (models/robots/README.md): the paper's 2 cm per 50 ms
# step forward plus a turn, reached within the wheel actuators' ctrlrange.
CONTRACT_FORWARD_SPEED_M_PER_S = 0.4
CONTRACT_TURN_RATE_RAD_PER_S = 6.0
# The paper's rangefinder directions, right to left [deg from +x].
PAPER_SENSOR_ANGLES_DEG = (-70.0, -50.0, -30.0, -10.0, 10.0, 30.0, 50.0, 70.0)
CENTRAL_RAYS = (3, 4)  # The two rays nearest +x, the paper's longer ones.
CASTER_LAYOUTS = ("front_back", "front", "back")
CHASSIS_SHAPES = ("box", "cylinder")
# With one caster, the fraction of the way from the axle to the caster where the centre of
# mass sits: the caster carries about this share of the weight, the wheels the rest.
SINGLE_CASTER_LOAD_FRACTION = 0.35
# Fixed parts, as in the shipped robots: wheel joints, tyre rolling friction, looks.
JOINT_DAMPING_N_M_S = 0.001
JOINT_ARMATURE_KG_M2 = 0.002
TYRE_TORSIONAL_FRICTION = 0.005
TYRE_ROLLING_FRICTION = 0.0001
WHEEL_VISUAL_HALF_WIDTH_M = 0.01
# A draw whose rays see its own wheels is drawn again, at most this many times in all.
MAX_DRAWS = 100
# A body on one caster whose chassis tilts more than this [deg] after driving straight at
# the paper's speed for DRIVE_TEST_S (from rest, settled for SETTLE_S) has reared up onto
# its chassis' edge: drawn again. On its wheels and casters it rides within a few degrees.
MAX_DRIVING_TILT_DEG = 15.0
SETTLE_S = 0.5
DRIVE_TEST_S = 2.0
PHYSICS_TIMESTEP_S = 0.005  # The arena's physics step (models/arenas/eight_maze.xml).
# The arena's maze walls are 0.3 m high: sensors above this would look over them.
MAX_SENSOR_HEIGHT_M = 0.25


@dataclasses.dataclass(frozen=True)
class Ranges:
    """The family: the interval each trait is drawn from (uniformly), and the odds of the
    discrete choices. The defaults cover the three shipped robots (reference, compact,
    heavy) and a 15 x 15 cm box robot on 5 cm wheels with a 20 cm track, 1.5 kg, kv 0.25,
    force range +-0.8 N m, ctrlrange +-25 rad/s and dragging casters.

    Attributes:
      box_probability: chance of a square box chassis; otherwise an upright cylinder.
      chassis_half_size_m: the cylinder's radius or the box's half side [m] (shipped 0.1).
      chassis_half_height_m: half the chassis' height [m] (shipped 0.02 .. 0.085).
      chassis_clearance_m: the chassis' bottom above the floor [m] (shipped 0.015 .. 0.045).
      wheel_radius_m: driven-wheel radius [m] (shipped 0.02 .. 0.045).
      track_width_m: distance between the wheels' centres [m] (shipped 0.12 .. 0.19).
      axle_offset_m: the axle's distance ahead of or behind the chassis centre [m]
        (shipped 0): behind with a front caster alone, ahead with a back one, either way
        with two.
      total_mass_kg: the whole robot's mass [kg] (shipped 0.6 .. 3.0).
      wheel_mass_kg: each wheel's mass [kg] (shipped 0.05).
      tyre_friction: the tyres' sliding friction coefficient (shipped 0.7 .. 1.2).
      caster_radius_m: caster ball radius [m] (shipped 0.008 .. 0.015).
      caster_position: the casters' distance from the centre as a fraction of the
        chassis half size (shipped 0.7 .. 0.75).
      caster_layouts: weight of each layout: "front_back" (two casters), "front" or
        "back" (one); normalised to probabilities.
      dragging_caster_probability: chance that the casters have friction 0, condim 1 and
        no priority, so that the floor's friction wins and they drag.
      sensor_ring_radius_m: the rangefinders' distance from the centre [m] (shipped 0.1).
      sensor_height_m: the rangefinders' height above the floor [m] (shipped 0.04 .. 0.2).
      sensor_splay_deg: turn of every ray away from +x [deg], the same for all (heavy: 2).
      sensor_jitter_deg: each ray's own turn beyond the splay is at most this [deg], zero
        mean across the rays (at most 5, so that the rays stay ordered).
      side_cutoff_m: the six side rays' range [m] (shipped 0.6, the paper's 60 units).
      central_cutoff_ratio: the two central rays' range over the side rays' (shipped 1.25).
      kv: the wheel velocity servos' gain [N m s / rad] (shipped 0.3 .. 1.5).
      force_range_n_m: the servos' torque bound [N m], symmetric (shipped 1 .. 6).
      ctrlrange_margin: the ctrlrange [rad/s] over the contract's speed requirement,
        (0.4 m/s + 6 rad/s x track/2) / wheel radius; 1 is the least that meets it
        (shipped 1.02 .. 1.18).
    """

    box_probability: float = 0.5
    chassis_half_size_m: tuple[float, float] = (0.07, 0.11)
    chassis_half_height_m: tuple[float, float] = (0.015, 0.09)
    chassis_clearance_m: tuple[float, float] = (0.01, 0.05)
    wheel_radius_m: tuple[float, float] = (0.02, 0.05)
    track_width_m: tuple[float, float] = (0.12, 0.21)
    axle_offset_m: tuple[float, float] = (0.0, 0.05)
    total_mass_kg: tuple[float, float] = (0.5, 3.2)
    wheel_mass_kg: tuple[float, float] = (0.03, 0.1)
    tyre_friction: tuple[float, float] = (0.6, 1.3)
    caster_radius_m: tuple[float, float] = (0.008, 0.02)
    caster_position: tuple[float, float] = (0.6, 0.85)
    caster_layouts: Mapping[str, float] = dataclasses.field(
        default_factory=lambda: {"front_back": 0.6, "front": 0.2, "back": 0.2}
    )
    dragging_caster_probability: float = 0.2
    sensor_ring_radius_m: tuple[float, float] = (0.08, 0.12)
    sensor_height_m: tuple[float, float] = (0.03, 0.22)
    sensor_splay_deg: tuple[float, float] = (-3.0, 3.0)
    sensor_jitter_deg: float = 2.0
    side_cutoff_m: tuple[float, float] = (0.5, 0.7)
    central_cutoff_ratio: tuple[float, float] = (1.15, 1.35)
    kv: tuple[float, float] = (0.2, 1.6)
    force_range_n_m: tuple[float, float] = (0.6, 6.5)
    ctrlrange_margin: tuple[float, float] = (1.0, 1.35)

    def __post_init__(self) -> None:
        check_ranges(self)


# Each interval trait's physical bounds (low, high, why): a range must lie inside them.
_INTERVAL_LIMITS: dict[str, tuple[float, float, str]] = {
    "chassis_half_size_m": (0.02, 0.3, "a size [m]"),
    "chassis_half_height_m": (0.005, 0.2, "a size [m]"),
    "chassis_clearance_m": (0.002, 0.2, "a height above the floor [m]"),
    "wheel_radius_m": (0.005, 0.2, "a size [m]"),
    "track_width_m": (0.02, 0.6, "a distance [m]"),
    "axle_offset_m": (0.0, 0.2, "a distance [m]"),
    "total_mass_kg": (0.05, 100.0, "a mass [kg]"),
    "wheel_mass_kg": (0.001, 10.0, "a mass [kg]"),
    "tyre_friction": (0.01, 10.0, "a friction coefficient"),
    "caster_radius_m": (0.002, 0.1, "a size [m]"),
    "caster_position": (0.0, 1.0, "a fraction of the chassis half size"),
    "sensor_ring_radius_m": (0.01, 0.3, "a distance [m]"),
    "sensor_height_m": (0.005, MAX_SENSOR_HEIGHT_M, "a height below the 0.3 m walls [m]"),
    "sensor_splay_deg": (-8.0, 15.0, "a turn that keeps the rays ordered and sideways [deg]"),
    "side_cutoff_m": (0.05, 5.0, "a range [m]"),
    "central_cutoff_ratio": (0.5, 3.0, "a ratio of ranges"),
    "kv": (0.01, 100.0, "a gain [N m s / rad]"),
    "force_range_n_m": (0.05, 100.0, "a torque [N m]"),
    "ctrlrange_margin": (1.0, 10.0, "a ratio to the contract's speed requirement, at least 1"),
}
_PROBABILITIES = ("box_probability", "dragging_caster_probability")
_MAX_SENSOR_JITTER_DEG = 5.0  # Below half the rays' 20 degree spacing less the splay.


def _number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UsageError(f"ranges key {name!r} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise UsageError(f"ranges key {name!r} must be a finite number, got {value!r}")
    return number


def check_ranges(ranges: Ranges) -> None:
    """Checks every range: [min, max] with min <= max, inside its physical bounds;
    probabilities in [0, 1]; caster layout weights known, >= 0 and not all 0.

    Raises:
      UsageError: one line naming the first bad key.
    """
    for name, (low, high, why) in _INTERVAL_LIMITS.items():
        value = getattr(ranges, name)
        if not isinstance(value, tuple | list) or len(value) != 2:
            raise UsageError(f"ranges key {name!r} must be [min, max], got {value!r}")
        lo, hi = (_number(v, name) for v in value)
        if lo > hi:
            raise UsageError(f"ranges key {name!r}: min {lo:g} is above max {hi:g}")
        if lo < low or hi > high:
            raise UsageError(
                f"ranges key {name!r} must lie in [{low:g}, {high:g}] ({why}), got [{lo:g}, {hi:g}]"
            )
    for name in _PROBABILITIES:
        p = _number(getattr(ranges, name), name)
        if not 0.0 <= p <= 1.0:
            raise UsageError(f"ranges key {name!r} must be a probability in [0, 1], got {p:g}")
    jitter = _number(ranges.sensor_jitter_deg, "sensor_jitter_deg")
    if not 0.0 <= jitter <= _MAX_SENSOR_JITTER_DEG:
        raise UsageError(
            f"ranges key 'sensor_jitter_deg' must lie in [0, {_MAX_SENSOR_JITTER_DEG:g}] "
            f"(so that the rays stay ordered), got {jitter:g}"
        )
    layouts = ranges.caster_layouts
    if not isinstance(layouts, Mapping):
        raise UsageError(f"ranges key 'caster_layouts' must be a table, got {layouts!r}")
    for layout, weight in layouts.items():
        if layout not in CASTER_LAYOUTS:
            raise UsageError(
                f"ranges key 'caster_layouts.{layout}' is unknown (known: "
                f"{', '.join(CASTER_LAYOUTS)})"
            )
        if _number(weight, f"caster_layouts.{layout}") < 0:
            raise UsageError(f"ranges key 'caster_layouts.{layout}' must be >= 0, got {weight}")
    if not sum(float(w) for w in layouts.values()) > 0:
        raise UsageError("ranges key 'caster_layouts' needs a positive weight for one layout")


def ranges_from_toml(path: str | os.PathLike) -> Ranges:
    """The defaults, overridden by a TOML file's keys (the `Ranges` fields:
    `wheel_radius_m = [0.02, 0.04]`, `box_probability = 0.3`, a `[caster_layouts]` table).

    Raises:
      UsageError: on an unreadable file, an unknown key, a value of the wrong type, or a
        range with min > max or outside its bounds (one line naming the key).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise UsageError(f"{path}: unreadable ranges file ({first_line(error)})") from None
    known = {f.name for f in dataclasses.fields(Ranges)}
    for key in data:
        if key not in known:
            raise UsageError(
                f"{path}: unknown ranges key {key!r} (known: {', '.join(sorted(known))})"
            )
    values = {
        key: tuple(value) if isinstance(value, list) else value for key, value in data.items()
    }
    if isinstance(values.get("caster_layouts"), Mapping):
        values["caster_layouts"] = dict(values["caster_layouts"])
    try:
        return Ranges(**values)
    except UsageError as error:
        raise UsageError(f"{path}: {error}") from None


@dataclasses.dataclass(frozen=True)
class Body:
    """One drawn robot: every trait the file is written from (units as in `Ranges`).

    `ctrlrange_rad_s` is derived, not drawn: `ctrlrange_margin` times the contract's speed
    requirement for this body's wheel radius and track (`speed_requirement_rad_s`).
    """

    seed: int
    chassis_shape: str
    chassis_half_size_m: float
    chassis_half_height_m: float
    chassis_clearance_m: float
    wheel_radius_m: float
    track_width_m: float
    axle_x_m: float
    total_mass_kg: float
    wheel_mass_kg: float
    tyre_friction: float
    caster_layout: str
    caster_radius_m: float
    caster_position: float
    dragging_casters: bool
    sensor_ring_radius_m: float
    sensor_height_m: float
    sensor_angles_deg: tuple[float, ...]
    side_cutoff_m: float
    central_cutoff_m: float
    kv: float
    force_range_n_m: float
    ctrlrange_rad_s: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def speed_requirement_rad_s(wheel_radius_m: float, track_width_m: float) -> float:
    """The least wheel speed bound the contract asks for [rad/s]: the paper's forward
    speed plus a 6 rad/s turn, (0.4 m/s + 6 rad/s x track/2) / wheel radius."""
    return (
        CONTRACT_FORWARD_SPEED_M_PER_S + CONTRACT_TURN_RATE_RAD_PER_S * track_width_m / 2
    ) / wheel_radius_m


def _uniform(random: np.random.Generator, bounds: tuple[float, float], digits: int) -> float:
    """A uniform draw in `bounds`, rounded to `digits` decimals (a readable file), kept in
    the bounds."""
    low, high = float(bounds[0]), float(bounds[1])
    return min(max(round(float(random.uniform(low, high)), digits), low), high)


def _choice(random: np.random.Generator, weights: Mapping[str, float]) -> str:
    names = [name for name in CASTER_LAYOUTS if name in weights]
    p = np.array([float(weights[name]) for name in names])
    return names[int(random.choice(len(names), p=p / p.sum()))]


def _draw(seed: int, random: np.random.Generator, ranges: Ranges) -> Body:
    """One body from `random`, trait after trait in a fixed order."""
    shape = "box" if random.random() < ranges.box_probability else "cylinder"
    half_size = _uniform(random, ranges.chassis_half_size_m, 4)
    half_height = _uniform(random, ranges.chassis_half_height_m, 4)
    clearance = _uniform(random, ranges.chassis_clearance_m, 4)
    radius = _uniform(random, ranges.wheel_radius_m, 4)
    track = _uniform(random, ranges.track_width_m, 4)
    axle_offset = _uniform(random, ranges.axle_offset_m, 4)
    total_mass = _uniform(random, ranges.total_mass_kg, 3)
    wheel_mass = _uniform(random, ranges.wheel_mass_kg, 3)
    tyre_friction = _uniform(random, ranges.tyre_friction, 2)
    layout = _choice(random, ranges.caster_layouts)
    caster_radius = _uniform(random, ranges.caster_radius_m, 4)
    caster_position = _uniform(random, ranges.caster_position, 3)
    dragging = bool(random.random() < ranges.dragging_caster_probability)
    ring = _uniform(random, ranges.sensor_ring_radius_m, 4)
    height = _uniform(random, ranges.sensor_height_m, 4)
    splay = float(random.uniform(*ranges.sensor_splay_deg))
    # Each ray's own turn: zero mean across the rays (the splay is their mean turn), each
    # within +-sensor_jitter_deg of it.
    jitter = random.uniform(-ranges.sensor_jitter_deg / 2, ranges.sensor_jitter_deg / 2, 8)
    jitter -= jitter.mean()
    angles = tuple(
        round(nominal + math.copysign(splay + float(extra), nominal), 3)
        for nominal, extra in zip(PAPER_SENSOR_ANGLES_DEG, jitter, strict=True)
    )
    side_cutoff = _uniform(random, ranges.side_cutoff_m, 3)
    ratio = _uniform(random, ranges.central_cutoff_ratio, 3)
    central_cutoff = round(side_cutoff * ratio, 4)
    kv = _uniform(random, ranges.kv, 3)
    force = _uniform(random, ranges.force_range_n_m, 2)
    margin = float(random.uniform(*ranges.ctrlrange_margin))
    # Rounded up to 0.01 rad/s, so that a margin of 1 still meets the requirement.
    ctrlrange = math.ceil(100 * margin * speed_requirement_rad_s(radius, track)) / 100
    # The axle sits away from a lone caster, so that the body stands on a tripod.
    either_way = 1.0 if random.random() < 0.5 else -1.0
    direction = {"front": -1.0, "back": 1.0}.get(layout, either_way)
    return Body(
        seed=seed,
        chassis_shape=shape,
        chassis_half_size_m=half_size,
        chassis_half_height_m=half_height,
        chassis_clearance_m=clearance,
        wheel_radius_m=radius,
        track_width_m=track,
        axle_x_m=direction * axle_offset if axle_offset else 0.0,
        total_mass_kg=total_mass,
        wheel_mass_kg=wheel_mass,
        tyre_friction=tyre_friction,
        caster_layout=layout,
        caster_radius_m=caster_radius,
        caster_position=caster_position,
        dragging_casters=dragging,
        sensor_ring_radius_m=ring,
        sensor_height_m=height,
        sensor_angles_deg=angles,
        side_cutoff_m=side_cutoff,
        central_cutoff_m=central_cutoff,
        kv=kv,
        force_range_n_m=force,
        ctrlrange_rad_s=ctrlrange,
    )


def _f(value: float) -> str:
    """A number as the file writes it: up to 6 significant digits, no "-0"."""
    text = f"{value:.6g}"
    return "0" if text in ("-0", "0") else text


def _vec(*values: float) -> str:
    return " ".join(_f(v) for v in values)


def _caster_xs(body: Body) -> list[tuple[str, float]]:
    x = body.caster_position * body.chassis_half_size_m
    return [
        (name, sign * x)
        for name, sign in (("caster_front", 1.0), ("caster_back", -1.0))
        if body.caster_layout == "front_back" or name.endswith(body.caster_layout)
    ]


def _chassis_inertia(body: Body, mass: float) -> tuple[float, float, float]:
    """The chassis' principal moments of inertia [kg m^2] as a solid of its shape."""
    a, h = body.chassis_half_size_m, body.chassis_half_height_m
    if body.chassis_shape == "box":
        side = mass * (a * a + h * h) / 3
        return side, side, mass * 2 * a * a / 3
    side = mass * (3 * a * a + 4 * h * h) / 12
    return side, side, mass * a * a / 2


def _chassis_shape(body: Body) -> str:
    """The chassis geom's type and size attributes."""
    if body.chassis_shape == "box":
        size = _vec(body.chassis_half_size_m, body.chassis_half_size_m, body.chassis_half_height_m)
        return f'type="box" size="{size}"'
    return f'type="cylinder" size="{_vec(body.chassis_half_size_m, body.chassis_half_height_m)}"'


def _sensor_lines(body: Body) -> tuple[list[str], list[str]]:
    """The rangefinders' site lines and sensor lines, right to left."""
    sites, sensors = [], []
    for index, (nominal, degrees) in enumerate(
        zip(PAPER_SENSOR_ANGLES_DEG, body.sensor_angles_deg, strict=True)
    ):
        name = f"range_{'m' if nominal < 0 else 'p'}{abs(nominal):.0f}"  # The paper's ray.
        a = math.radians(degrees)
        ring = body.sensor_ring_radius_m
        position = _vec(
            round(ring * math.cos(a), 5), round(ring * math.sin(a), 5), body.sensor_height_m
        )
        axis = _vec(round(math.cos(a), 6), round(math.sin(a), 6), 0)
        sites.append(
            f'      <site name="{name}" class="rangefinder" pos="{position}" zaxis="{axis}"/>'
        )
        cutoff = body.central_cutoff_m if index in CENTRAL_RAYS else body.side_cutoff_m
        sensors.append(f'    <rangefinder name="{name}" site="{name}" cutoff="{_f(cutoff)}"/>')
    return sites, sensors


def _wheel_lines(body: Body) -> list[str]:
    lines = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        position = _vec(body.axle_x_m, sign * body.track_width_m / 2, body.wheel_radius_m)
        lines += [
            f'      <body name="{side}_wheel" pos="{position}">',
            f'        <joint name="{side}_wheel" type="hinge" axis="0 1 0"/>',
            f'        <geom name="{side}_wheel" class="wheel"/>',
            f'        <geom name="{side}_wheel_visual" class="wheel_visual"/>',
            "      </body>",
        ]
    return lines


def body_xml(body: Body) -> str:
    """The MJCF text of `body`, in the shipped robots' layout (default classes, a visual
    and a collision class, sites and sensors named after their angle)."""
    model = f"family_{body.seed}"
    chassis_z = body.chassis_clearance_m + body.chassis_half_height_m
    casters = _caster_xs(body)
    if body.caster_layout == "front_back":
        com_x = body.axle_x_m
    else:
        com_x = body.axle_x_m + SINGLE_CASTER_LOAD_FRACTION * (casters[0][1] - body.axle_x_m)
    chassis_mass = round(body.total_mass_kg - 2 * body.wheel_mass_kg, 4)
    inertia = _vec(*(round(i, 7) for i in _chassis_inertia(body, chassis_mass)))
    shape = _chassis_shape(body)
    if body.dragging_casters:
        caster_contact = 'friction="0 0 0" condim="1"'
        caster_note = "Friction 0, condim 1, no priority: the floor's friction wins, they drag."
    else:
        caster_contact = 'condim="1" priority="1"'
        caster_note = "condim 1 with priority over the floor: frictionless, passive casters."
    caster_lines = [
        f'      <geom name="{name}" class="caster" '
        f'pos="{_vec(round(x, 5), 0, body.caster_radius_m)}"/>'
        for name, x in casters
    ]
    sites, sensors = _sensor_lines(body)
    top = chassis_z + body.chassis_half_height_m
    nose = _vec(round(0.7 * body.chassis_half_size_m, 5), 0, round(top + 0.002, 5))
    traits = [f"    {key} = {value}" for key, value in body.to_dict().items() if key != "seed"]
    wheel_size = _vec(body.wheel_radius_m, WHEEL_VISUAL_HALF_WIDTH_M)
    tyre = _vec(body.tyre_friction, TYRE_TORSIONAL_FRICTION, TYRE_ROLLING_FRICTION)
    ctrl = _vec(-body.ctrlrange_rad_s, body.ctrlrange_rad_s)
    force = _vec(-body.force_range_n_m, body.force_range_n_m)
    lines = [
        "<!--",
        f"  Robot {body.seed} of robotmaze's body family, written by `robotmaze make-robot`",
        "  (robotmaze/world/robot_family.py) from that seed and its ranges. It follows the",
        "  robot contract (models/robots/README.md). Frame: z = 0 is the floor, +x is forward.",
        "  No free joint: the arena adds it. Its traits:",
        *traits,
        "-->",
        f'<mujoco model="{model}">',
        '  <compiler autolimits="true"/>',
        "",
        "  <default>",
        f'    <default class="{model}">',
        f'      <joint damping="{_f(JOINT_DAMPING_N_M_S)}" armature="{_f(JOINT_ARMATURE_KG_M2)}"/>',
        '      <default class="visual">',
        '        <geom group="2" contype="0" conaffinity="0" density="0"/>',
        '        <default class="wheel_visual">',
        f'          <geom type="cylinder" size="{wheel_size}" zaxis="0 1 0" rgba="0.1 0.1 0.1 1"/>',
        "        </default>",
        "      </default>",
        '      <default class="collision">',
        '        <geom group="3"/>',
        '        <default class="wheel">',
        "          <!-- Tyre: a sphere of the wheel's radius, one smooth contact with the"
        " floor. -->",
        f'          <geom type="sphere" size="{_f(body.wheel_radius_m)}" '
        f'mass="{_f(body.wheel_mass_kg)}" friction="{tyre}"',
        '            rgba="0.1 0.1 0.1 1"/>',
        "        </default>",
        '        <default class="caster">',
        f"          <!-- {caster_note} -->",
        f'          <geom type="sphere" size="{_f(body.caster_radius_m)}" {caster_contact}',
        '            rgba="0.6 0.6 0.6 1"/>',
        "        </default>",
        "      </default>",
        '      <default class="rangefinder">',
        '        <site type="sphere" size="0.006" rgba="1 0.2 0.2 1" group="2"/>',
        "      </default>",
        "      <!-- Wheel angular velocity servo [rad/s]; kv in N m s / rad. -->",
        f'      <velocity kv="{_f(body.kv)}" ctrlrange="{ctrl}" forcerange="{force}"/>',
        "    </default>",
        "  </default>",
        "",
        "  <worldbody>",
        f'    <body name="{CHASSIS}" childclass="{model}">',
        f'      <inertial pos="{_vec(round(com_x, 5), 0, chassis_z)}" '
        f'mass="{_f(chassis_mass)}" diaginertia="{inertia}"/>',
        f'      <geom name="chassis" class="collision" {shape} pos="{_vec(0, 0, chassis_z)}"',
        '        mass="0" rgba="0.2 0.45 0.8 1"/>',
        f'      <geom name="chassis_visual" class="visual" {shape} pos="{_vec(0, 0, chassis_z)}"',
        '        rgba="0.2 0.45 0.8 1"/>',
        f'      <geom name="nose" class="visual" type="box" size="0.02 0.01 0.002" pos="{nose}"',
        '        rgba="1 1 1 1"/>',
        *caster_lines,
        "",
        *sites,
        "",
        *_wheel_lines(body),
        "    </body>",
        "  </worldbody>",
        "",
        "  <actuator>",
        f'    <velocity name="{WHEEL_ACTUATORS[0]}" joint="left_wheel" class="{model}"/>',
        f'    <velocity name="{WHEEL_ACTUATORS[1]}" joint="right_wheel" class="{model}"/>',
        "  </actuator>",
        "",
        "  <sensor>",
        "    <!-- Right to left; the two central rays are the longer ones. -->",
        *sensors,
        "  </sensor>",
        "</mujoco>",
    ]
    return "\n".join(lines) + "\n"


def rays_see_own_wheels(xml: str) -> bool:
    """Whether any rangefinder of the robot file `xml`, compiled alone (no floor, no
    walls) and at rest, hits something: the only things there are its own wheels."""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    sensors = np.flatnonzero(model.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER)
    return bool(np.any(data.sensordata[model.sensor_adr[sensors]] >= 0))


def driving_tilt_deg(xml: str) -> float:
    """The chassis' tilt [deg] once the robot file `xml`, on a flat floor with the arena's
    physics, has settled (`SETTLE_S`) and then driven straight at the paper's speed for
    `DRIVE_TEST_S`: near 0 on its wheels and casters, tens of degrees when it has reared
    up onto its chassis' edge."""
    robot = mjcf.from_xml_string(xml)
    scene = mjcf.RootElement()
    scene.option.timestep = PHYSICS_TIMESTEP_S
    scene.option.integrator = "implicitfast"
    scene.worldbody.add("geom", type="plane", size=[2, 2, 0.1])
    scene.attach(robot).add("freejoint")
    physics = mjcf.Physics.from_mjcf_model(scene)
    model, data = physics.model.ptr, physics.data.ptr
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{robot.model}/{CHASSIS}")
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{robot.model}/left_wheel")
    speed = CONTRACT_FORWARD_SPEED_M_PER_S / float(model.geom_size[wheel, 0])
    for command, seconds in ((0.0, SETTLE_S), (speed, DRIVE_TEST_S)):
        data.ctrl[:] = command
        mujoco.mj_step(model, data, round(seconds / PHYSICS_TIMESTEP_S))
    return float(np.degrees(np.arccos(np.clip(data.xmat[chassis, 8], -1.0, 1.0))))


def draw_body(seed: int, ranges: Ranges | None = None) -> Body:
    """The body of `seed` in `ranges` (the defaults if None): the first draw of
    `default_rng(seed)` whose rays clear its wheels.

    Raises:
      UsageError: on a bad seed, or ranges in which no draw of `MAX_DRAWS` has clear rays.
    """
    seed = check_seed(seed)
    ranges = ranges if ranges is not None else Ranges()
    random = np.random.default_rng(seed)
    for _ in range(MAX_DRAWS):
        body = _draw(seed, random, ranges)
        xml = body_xml(body)
        if rays_see_own_wheels(xml):
            continue
        # Two casters hold the chassis level; on one it may rear up as it starts.
        if body.caster_layout == "front_back" or driving_tilt_deg(xml) <= MAX_DRIVING_TILT_DEG:
            return body
    raise UsageError(
        f"in {MAX_DRAWS} draws from seed {seed} every body's rangefinders see its own wheels "
        f"or it rides tilted more than {MAX_DRIVING_TILT_DEG:g} deg: raise "
        "sensor_height_m or sensor_ring_radius_m, lower wheel_radius_m, or give more weight "
        "to caster_layouts.front_back"
    )


def make_robot(seed: int, ranges: Ranges | None = None) -> str:
    """The MJCF text of the family's robot `seed` (see `draw_body`); the same seed and
    ranges give the same text byte for byte."""
    return body_xml(draw_body(seed, ranges))


def write_robot(seed: int, ranges: Ranges | None, out: str | os.PathLike) -> Body:
    """Writes robot `seed` to `out` atomically, after checking the written file against
    the contract (`robot.check_robot`, what `robotmaze check-robot` runs).

    Returns:
      The body written.

    Raises:
      UsageError: on a bad seed or ranges, or a file that cannot be written.
    """
    body = draw_body(seed, ranges)

    def verify(written: Path) -> None:
        try:
            check_robot(written)
        except RobotContractError as error:  # A generator's fault: say which file it was.
            raise RobotContractError(f"generated robot {seed} for {out}: {error}") from None

    with atomic_path(out, ".xml", verify=verify) as tmp:
        tmp.write_text(body_xml(body))
    return body


# Traits read back from a compiled robot.


def read_traits(path: str | os.PathLike) -> dict[str, Any]:
    """The family's traits of any robot file that follows the contract, read from its
    compiled model (for a generated robot, its drawn traits up to rounding).

    Keys as `Ranges`' fields: the interval traits as numbers, `chassis_shape`,
    `caster_layout` ("none" without caster spheres, whose radius and position are then
    None), `dragging_casters`, and `sensor_jitter_deg` (the largest ray's turn beyond the
    common `sensor_splay_deg`). The chassis is its first colliding box or cylinder, the
    casters its colliding spheres.

    Raises:
      RobotContractError: when the file breaks the contract.
      UsageError: when its chassis has no colliding box or cylinder.
    """
    params = check_robot(path)
    model = mujoco.MjModel.from_xml_path(str(params.path))
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, CHASSIS)
    geoms = range(
        model.body_geomadr[chassis], model.body_geomadr[chassis] + model.body_geomnum[chassis]
    )
    colliding = [g for g in geoms if model.geom_contype[g] | model.geom_conaffinity[g]]
    box, cylinder, sphere = (
        int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CYLINDER),
        int(mujoco.mjtGeom.mjGEOM_SPHERE),
    )  # fmt: skip
    hull = next((g for g in colliding if int(model.geom_type[g]) in (box, cylinder)), None)
    if hull is None:
        raise UsageError(
            f"robot file {path}: its chassis has no colliding box or cylinder, so the "
            "family's chassis traits cannot be read from it"
        )
    is_box = int(model.geom_type[hull]) == box
    half_size = float(max(model.geom_size[hull, :2]) if is_box else model.geom_size[hull, 0])
    half_height = float(model.geom_size[hull, 2 if is_box else 1])
    casters = [g for g in colliding if int(model.geom_type[g]) == sphere]
    xs = [float(model.geom_pos[g, 0]) for g in casters]
    front, back = any(x > 0 for x in xs), any(x < 0 for x in xs)
    layout = "front_back" if front and back else "front" if front else "back" if back else "none"
    actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WHEEL_ACTUATORS]
    wheel_bodies = [model.jnt_bodyid[model.actuator_trnid[a, 0]] for a in actuators]
    wheel_geoms = [
        next(
            g
            for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
            if model.geom_contype[g] | model.geom_conaffinity[g]
        )
        for b in wheel_bodies
    ]
    angles = np.degrees(params.sensor_angles)
    outward = np.sign(PAPER_SENSOR_ANGLES_DEG) * (angles - PAPER_SENSOR_ANGLES_DEG)
    splay = float(np.mean(outward))
    sensors = np.flatnonzero(model.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER)
    sites = model.sensor_objid[sensors]
    central = np.isin(np.arange(len(sensors)), CENTRAL_RAYS)
    side_cutoff = float(np.mean(params.sensor_cutoffs[~central]))
    ctrlrange = float(np.min(np.abs(params.wheel_ctrlrange)))
    return {
        "chassis_shape": "box" if is_box else "cylinder",
        "chassis_half_size_m": half_size,
        "chassis_half_height_m": half_height,
        "chassis_clearance_m": float(model.geom_pos[hull, 2]) - half_height,
        "wheel_radius_m": params.wheel_radius,
        "track_width_m": params.track_width,
        "axle_offset_m": float(np.mean([abs(model.body_pos[b, 0]) for b in wheel_bodies])),
        "total_mass_kg": params.mass,
        "wheel_mass_kg": float(np.mean(model.body_mass[wheel_bodies])),
        "tyre_friction": float(np.mean(model.geom_friction[wheel_geoms, 0])),
        "caster_layout": layout,
        "caster_radius_m": float(np.mean(model.geom_size[casters, 0])) if casters else None,
        "caster_position": float(np.mean(np.abs(xs))) / half_size if casters else None,
        "dragging_casters": bool(
            any(model.geom_condim[g] != 1 or model.geom_priority[g] < 1 for g in casters)
        ),
        "sensor_ring_radius_m": float(np.mean(np.linalg.norm(model.site_pos[sites, :2], axis=1))),
        "sensor_height_m": float(np.mean(params.sensor_heights)),
        "sensor_splay_deg": splay,
        "sensor_jitter_deg": float(np.max(np.abs(outward - splay))),
        "side_cutoff_m": side_cutoff,
        "central_cutoff_ratio": float(np.mean(params.sensor_cutoffs[central])) / side_cutoff,
        "kv": float(np.mean(model.actuator_gainprm[actuators, 0])),
        "force_range_n_m": float(np.min(np.abs(model.actuator_forcerange[actuators]))),
        "ctrlrange_margin": ctrlrange
        / speed_requirement_rad_s(params.wheel_radius, params.track_width),
    }


# Read-back traits may differ from the drawn ones by the file's rounding.
_TOLERANCE = 1e-3


def outside(traits: Mapping[str, Any], ranges: Ranges | None = None) -> list[str]:
    """The traits (of `read_traits`) that lie outside `ranges` (the defaults if None), each
    as "name value not in [min, max]" (or "name has probability 0"); [] when all are in."""
    ranges = ranges if ranges is not None else Ranges()
    problems = []
    for name in _INTERVAL_LIMITS:
        low, high = getattr(ranges, name)
        if traits[name] is None:
            problems.append(f"{name} missing")
            continue
        value = float(traits[name])
        if not low - _TOLERANCE <= value <= high + _TOLERANCE:
            problems.append(f"{name} {value:g} not in [{low:g}, {high:g}]")
    if abs(traits["sensor_jitter_deg"]) > ranges.sensor_jitter_deg + _TOLERANCE:
        problems.append(
            f"sensor_jitter_deg {traits['sensor_jitter_deg']:g} above {ranges.sensor_jitter_deg:g}"
        )
    odds = {
        "chassis_shape": ranges.box_probability
        if traits["chassis_shape"] == "box"
        else 1 - ranges.box_probability,
        "caster_layout": float(ranges.caster_layouts.get(traits["caster_layout"], 0.0)),
        "dragging_casters": ranges.dragging_caster_probability
        if traits["dragging_casters"]
        else 1 - ranges.dragging_caster_probability,
    }
    problems += [f"{name} {traits[name]} has probability 0" for name, p in odds.items() if p <= 0]
    return problems


def is_family_name(robot: object) -> bool:
    """Whether a robot argument names a body of the family (`family:SEED`)."""
    return isinstance(robot, str) and robot.startswith(FAMILY_PREFIX)


def family_seed(name: str) -> int:
    """The seed of a `family:SEED` robot name.

    Raises:
      RobotContractError: when SEED is not a whole number >= 0.
    """
    text = name[len(FAMILY_PREFIX) :]
    if not text.isdigit():
        raise RobotContractError(
            f"robot {name!r}: after {FAMILY_PREFIX!r} give the body's seed, a whole number "
            f">= 0 (e.g. {FAMILY_PREFIX}7)"
        )
    return check_seed(int(text))


@functools.cache
def family_path(name: str) -> Path:
    """The robot file of `family:SEED` (the default ranges): written on first use to
    `CACHE_VARIABLE`'s folder (or the system's temporary one) under a name holding a
    digest of its text, so that a changed generator never reads an old file, and
    checked against the contract as it is written (`write_robot`).

    Raises:
      RobotContractError: on a bad name.
    """
    seed = family_seed(name)
    xml = make_robot(seed)
    digest = hashlib.sha256(xml.encode()).hexdigest()[:12]
    folder = Path(os.environ.get(CACHE_VARIABLE) or tempfile.gettempdir()) / "robotmaze-family"
    path = folder / f"family_{seed}_{digest}.xml"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        write_robot(seed, None, path)
    return path
