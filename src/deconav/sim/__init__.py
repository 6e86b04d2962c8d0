"""The simulator: static maps, kinematics, lidar and moving obstacles, batched and compiled.

Numbers only: nothing here knows about rewards, observations or learning. Importing this package
starts numba's thread pool with deconav's defaults (:mod:`deconav.sim.threads`: why, and how the
user's environment variables win).
"""

from deconav.sim.batch import BatchSim, scan, set_sim_threads
from deconav.sim.grid import OccupancyGrid, load_map_server, rasterize, save_map_server
from deconav.sim.threads import configure_thread_pool
from deconav.sim.world import DiscSpec, EpisodeSpec, LidarSpec, RobotSpec, WorldSpec

# Importing the modules above starts no pool; nothing of deconav can start one before this.
configure_thread_pool()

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
