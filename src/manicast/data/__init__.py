"""Motion data: one :class:`Episode` model, readers and writers for real formats, windowing."""

from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.io import detect_format, read_episodes
from manicast.errors import DataError

__all__ = ["DataError", "Episode", "PersonTrack", "TransitionWindow", "detect_format", "read_episodes"]
