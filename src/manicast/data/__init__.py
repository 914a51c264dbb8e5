"""Motion data: one :class:`Episode` model, readers and writers for real formats, windowing."""

from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.errors import DataError

__all__ = ["DataError", "Episode", "PersonTrack", "TransitionWindow"]
