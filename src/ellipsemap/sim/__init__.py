"""A 2D world of moving elliptical cylinders, a robot carrying a LIDAR, and scenarios (numpy only).

    from ellipsemap.sim import load_scenario, list_scenarios, run
    rec = run("table6/psi=45")          # Recording: stamps, ranges, robot_pose, truth, ...
    for frame in rec: ...

Modules: ``trajectory`` (analytic static / linear / circular motion), ``world`` (objects, walls,
robot, sensor mount), ``raycast`` (the tilted-scan ray caster), ``simulate`` (frames, noise,
recordings), ``scenario`` (``conf/sim/scenario/*.yaml``, the paper's table sweeps).
"""

from ellipsemap.sim.scenario import (
    Scenario,
    list_scenarios,
    list_sweeps,
    load_scenario,
    scenario_from_dict,
    sweep,
)
from ellipsemap.sim.simulate import Frame, ObjectTruth, Recording, Simulation, run
from ellipsemap.sim.trajectory import Circle, Linear, Sinusoid, Static, Trajectory, trajectory_from_dict
from ellipsemap.sim.world import FLOOR, MISS, TRUTH_FIELDS, WALL, Robot, SensorMount, SimObject, Wall, World

__all__ = [
    "Scenario",
    "list_scenarios",
    "list_sweeps",
    "load_scenario",
    "scenario_from_dict",
    "sweep",
    "Frame",
    "ObjectTruth",
    "Recording",
    "Simulation",
    "run",
    "Circle",
    "Linear",
    "Sinusoid",
    "Static",
    "Trajectory",
    "trajectory_from_dict",
    "FLOOR",
    "MISS",
    "TRUTH_FIELDS",
    "WALL",
    "Robot",
    "SensorMount",
    "SimObject",
    "Wall",
    "World",
]
