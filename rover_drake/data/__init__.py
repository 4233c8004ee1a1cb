"""The episode format: an atomic, resumable writer, the reader and per-tick samples (see README.md here).

The reader and writer are pure numpy; `rover_drake.data.collect` (the `rover-drake collect` command) imports
the station only when it runs.
"""

from rover_drake.data.format import ARRAY_SPECS, FORMAT_NAME, FORMAT_VERSION, META_KEYS
from rover_drake.data.reader import Episode, EpisodeDataset
from rover_drake.data.writer import done_indices, open_dataset, write_episode, write_rejected

__all__ = ["ARRAY_SPECS", "FORMAT_NAME", "FORMAT_VERSION", "META_KEYS", "Episode", "EpisodeDataset",
           "done_indices", "open_dataset", "write_episode", "write_rejected"]
