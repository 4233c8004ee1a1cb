"""The episode format: an atomic, resumable writer, the reader and per-tick samples (see README.md here).

Pure numpy, no Drake: `rover_drake.rollout.collect` (the `rover-drake collect` command) runs the experts and
writes through this package.
"""

from rover_drake.data.format import ARRAY_SPECS, FORMAT_NAME, FORMAT_VERSION, META_KEYS
from rover_drake.data.reader import Episode, EpisodeDataset
from rover_drake.data.writer import done_indices, open_dataset, write_episode, write_rejected

__all__ = ["ARRAY_SPECS", "FORMAT_NAME", "FORMAT_VERSION", "META_KEYS", "Episode", "EpisodeDataset",
           "done_indices", "open_dataset", "write_episode", "write_rejected"]
