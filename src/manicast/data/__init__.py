"""Motion data: one :class:`Episode` model, readers and writers for real formats, windowing."""

from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.errors import DataError
from manicast.data.io import detect_format, read_episodes

__all__ = ["DataError", "Episode", "PersonTrack", "TransitionWindow", "detect_format", "read_episodes"]
