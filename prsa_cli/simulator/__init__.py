"""The simulator layer: worlds, robot, LiDAR, tasks, occupancy grids and rendering.

The public API (see docs/architecture.md, "Simulator contract", and docs/simulator.md):

>>> from prsa_cli.simulator import Simulator, load_world, evaluation_tasks
>>> world = load_world("senv2")
>>> task = evaluation_tasks(world, n=1)[0]
>>> sim = Simulator(world)
>>> sim.reset(task.start, np.random.default_rng(0))
>>> sim.step(0.3, 0.1); sim.ranges.shape
(190,)

numba kernels are imported on the first :class:`Simulator` built, not here.
"""

from prsa_cli.simulator.catalog import BUILTIN_WORLDS, DENV0_SCENARIOS, builtin_world_names, load_world
from prsa_cli.simulator.geometry import (
    Box,
    Circle,
    DynamicObstacle,
    Polygon,
    Pose,
    Region,
    Segment,
    StaticShape,
    Task,
    Vec2,
    WorldSpec,
)
from prsa_cli.simulator.lidar import LidarConfig, beam_angles
from prsa_cli.simulator.occupancy import OccupancyGrid, rasterize
from prsa_cli.simulator.render import render
from prsa_cli.simulator.robot import RobotConfig
from prsa_cli.simulator.simulator import D_COLL, Simulator
from prsa_cli.simulator.tasks import TaskSampler, evaluation_tasks

__all__ = [
    "BUILTIN_WORLDS",
    "DENV0_SCENARIOS",
    "D_COLL",
    "Box",
    "Circle",
    "DynamicObstacle",
    "LidarConfig",
    "OccupancyGrid",
    "Polygon",
    "Pose",
    "Region",
    "RobotConfig",
    "Segment",
    "Simulator",
    "StaticShape",
    "Task",
    "TaskSampler",
    "Vec2",
    "WorldSpec",
    "beam_angles",
    "builtin_world_names",
    "evaluation_tasks",
    "load_world",
    "rasterize",
    "render",
]
