"""Where the task's robot and walls are in the composed model: the indices it reads.

`Wiring.from_model` looks them up once, by the robot contract's names (`robot.CHASSIS`,
`robot.WHEEL_ACTUATORS`) under the namespace the robot was attached with, so that
`task.Physics`' accessors index MuJoCo's arrays directly every control step.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from robotmaze.world.maze import WALL_GROUP
from robotmaze.world.robot import CHASSIS, WHEEL_ACTUATORS


@dataclasses.dataclass(frozen=True)
class Wiring:
    """Indices of what the task reads in the composed model."""

    sensor_adr: np.ndarray  # (8,) sensordata address of each rangefinder.
    cutoffs: np.ndarray  # (8,) rangefinder cutoffs [m].
    sites: np.ndarray  # (8,) rangefinder site ids.
    chassis: int  # chassis body id.
    free_qpos: int  # qpos address of the free joint.
    wheel_qvel: np.ndarray  # (2,) qvel addresses of the wheel joints.
    actuators: np.ndarray  # (2,) left, right actuator ids.
    robot_body: np.ndarray  # (nbody,) bool: body belongs to the robot.
    robot_geom: np.ndarray  # (ngeom,) bool: geom belongs to the robot.
    wall_geom: np.ndarray  # (ngeom,) bool: geom is a maze wall.

    @classmethod
    def from_model(cls, model: mujoco.MjModel, namespace: str) -> Wiring:
        """Finds the robot (attached under `namespace`) and the walls in `model`."""

        def find(kind: mujoco.mjtObj, name: str) -> int:
            return mujoco.mj_name2id(model, kind, f"{namespace}/{name}")

        chassis = find(mujoco.mjtObj.mjOBJ_BODY, CHASSIS)
        rangefinders = np.flatnonzero(model.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER)
        actuators = np.array([find(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in WHEEL_ACTUATORS])
        wheel_joints = model.actuator_trnid[actuators, 0]
        # The free joint sits on the attachment frame, the chassis' root body.
        root = model.body_rootid[chassis]
        free_joint = int(model.body_jntadr[root])
        robot_body = model.body_rootid == root
        return cls(
            sensor_adr=model.sensor_adr[rangefinders].copy(),
            cutoffs=model.sensor_cutoff[rangefinders].copy(),
            sites=model.sensor_objid[rangefinders].copy(),
            chassis=chassis,
            free_qpos=int(model.jnt_qposadr[free_joint]),
            wheel_qvel=model.jnt_dofadr[wheel_joints].copy(),
            actuators=actuators,
            robot_body=robot_body,
            robot_geom=robot_body[model.geom_bodyid],
            wall_geom=(model.geom_group == WALL_GROUP)
            & (model.geom_bodyid == 0)
            & (model.geom_contype | model.geom_conaffinity > 0),
        )
