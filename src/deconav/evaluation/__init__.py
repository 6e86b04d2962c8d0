"""Running controllers through episodes: rollouts, metrics, pictures."""

from deconav.evaluation.rollout import EpisodeResult, make_controller, render_episode, run_episode

__all__ = ["EpisodeResult", "make_controller", "render_episode", "run_episode"]
