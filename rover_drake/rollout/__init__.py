"""Running episodes: the one episode runner, the recipe from flat settings to a loop, demonstrations and the
experts' success rates. Above `systems/`, below `eval/` and `bench/`."""

from rover_drake.rollout.episode import EpisodeResult, run_episode, run_expert_episode
from rover_drake.rollout.settings import LoopSettings, make_loop

__all__ = ["EpisodeResult", "run_episode", "run_expert_episode", "LoopSettings", "make_loop"]
