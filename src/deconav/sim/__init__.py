"""The simulator: static maps, kinematics, lidar and moving obstacles, batched and compiled.

Numbers only: nothing here knows about rewards, observations or learning.
"""

from deconav.sim.batch import BatchSim, scan, set_sim_threads
from deconav.sim.grid import OccupancyGrid, load_map_server, rasterize, save_map_server
from deconav.sim.world import DiscSpec, EpisodeSpec, LidarSpec, RobotSpec, WorldSpec

__all__ = [
    "BatchSim",
    "DiscSpec",
    "EpisodeSpec",
    "LidarSpec",
    "OccupancyGrid",
    "RobotSpec",
    "WorldSpec",
    "load_map_server",
    "rasterize",
    "save_map_server",
    "scan",
    "set_sim_threads",
]
