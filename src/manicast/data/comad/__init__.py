"""Reader and writer for the released CoMaD format (ManiCast, CoRL 2023).

Files of a release, as the authors published them::

    <root>/<task>/<split>/<task>_<n>.json          one episode: {person: frames x 25 markers x [x, y, z]}
    <root>/handover/handover_transitions.json      {episode file: {"timestamps": [["m:ss", "m:ss"], ...],
    <root>/reactive_stirring/reactive_stirring_transitions.json    "name": reaching person, "direction": ...}}
    <root>/reactive_stirring/reactive_stirring_metadata.json       {episode file: {"reaching_human": name}}
    <root>/splits.txt                              lines like data/comad_data/handover/test/handover_10.json
    <root>/mapping.json                            {marker name: index in a frame} (optional)

Annotation files are also accepted directly in ``<root>``. Episodes are 120 Hz, metres; a marker that
was not seen is written ``[0, 0, 0]`` and read as ``missing=True``.

Rules applied to the real files (each is logged where it matters):

* **Up axis.** The JSON is taken as z-up, as the authors' robot stack consumed it. ``up_axis="y"`` reads
  Motive's native y-up instead and maps ``(x, y, z) -> (x, -z, y)`` (+90 degrees about x, the same
  turn as :func:`manicast.data.rotations.up_axis_rotation` gives every other reader); the writer
  applies the inverse ``(x, y, z) -> (x, z, -y)``.
* **Timestamps** are ``"m:ss"``; the seconds may exceed 59 (``"0:61"`` in handover_2 means 61 s) and may
  carry a fraction (``"m:ss.s"``, written by :func:`format_timestamp` only when a time is fractional).
* **Windows** are kept as annotated, overlaps included. A window must start inside the episode and may
  end at most :data:`ANNOTATION_RESOLUTION_S` (the annotations' 1 s resolution) after its last frame;
  anything else raises :class:`DataError`. Table setting has no transitions file: the whole episode
  counts as transition (as in the release), stored as one window ``[0, duration]`` with
  ``metadata["all_transition"] = True``.
* **Person names** in the annotations that are not a person of the episode (the release's stirring
  metadata spells ``"Priwthish"`` once) are resolved to the unique person within Levenshtein distance
  :data:`MAX_NAME_EDIT_DISTANCE`, with a warning; the annotated spelling is kept in
  ``metadata["reaching_person_annotated"]``. No unique match raises :class:`DataError`. The files
  themselves are never changed.
* **Round trip.** :func:`write_comad_episode` writes each float32 coordinate as the shortest decimal
  that reads back to the same float32 (or rounds to ``decimals`` places when asked), so
  ``read(write(episode))`` returns the positions bit for bit (after that rounding).

Parsing uses ``orjson`` when it is installed (about 1.5x faster on a 60 s episode) and the standard
library otherwise; both give the same numbers. Validation is vectorised over all frames.

One concern per module:

* :mod:`~manicast.data.comad.annotations`: the small files (timestamps, transitions, stirring
  metadata, ``splits.txt``, ``mapping.json``) and person-name resolution.
* :mod:`~manicast.data.comad.parse`: the JSON reader of one episode file (:func:`read_comad_tracks`).
* :mod:`~manicast.data.comad.episode`: one episode with its annotations (:func:`read_comad_episode`).
* :mod:`~manicast.data.comad.layout`: directory layouts and splits (:func:`read_comad_directory`).
* :mod:`~manicast.data.comad.writer`: the lossless writer (:func:`write_comad_episode`,
  :func:`write_comad_directory`).
"""

from manicast.data.comad.annotations import (
    SPLITS,
    TransitionAnnotation,
    format_timestamp,
    parse_timestamp,
    read_mapping_file,
    read_reaching_metadata,
    read_splits_file,
    read_transitions_file,
)
from manicast.data.comad.episode import read_comad_episode
from manicast.data.comad.layout import find_comad_layout, is_episode_file, read_comad_directory
from manicast.data.comad.parse import read_comad_tracks
from manicast.data.comad.writer import shortest_float32_values, write_comad_directory, write_comad_episode

__all__ = [
    "SPLITS",
    "TransitionAnnotation",
    "find_comad_layout",
    "format_timestamp",
    "is_episode_file",
    "parse_timestamp",
    "read_comad_directory",
    "read_comad_episode",
    "read_comad_tracks",
    "read_mapping_file",
    "read_reaching_metadata",
    "read_splits_file",
    "read_transitions_file",
    "shortest_float32_values",
    "write_comad_directory",
    "write_comad_episode",
]
