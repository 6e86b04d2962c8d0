"""Controllers that are not learned: classical planners with a path follower, and scripted ones.

Every controller implements :class:`Controller`: ``reset(info)`` at the start of an episode and
``act(obs, info) -> action`` every step, so one evaluation loop drives planners and policies.
"""

from deconav.planners.base import Controller
from deconav.planners.reactive import GoalSeeker

__all__ = ["Controller", "GoalSeeker"]
