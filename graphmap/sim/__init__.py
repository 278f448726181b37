"""Deterministic simulator of the robot's input contract: a 2D indoor world, a legged-robot trajectory,
2D LiDAR, T265-like odometry, a D435-like RGB-D camera and a YOLO-like detector, written to a ROS 2 bag.

`simulate(out_dir, seed, duration_s)` is the entry point; `Simulation` generates messages in memory.
"""

from graphmap.sim.simulate import SimParams, SimResult, Simulation, TfMessage, simulate
from graphmap.sim.world import World, WorldObject, default_world, twin_rooms_world

__all__ = [
    "SimParams", "SimResult", "Simulation", "TfMessage", "World", "WorldObject", "default_world", "simulate",
    "twin_rooms_world",
]
