"""Episode scripts of the three CoMaD tasks: reactive stirring, handover, table setting (paper, appendix).

Each script places two :class:`~manicast.data.synth.actor.Actor` s in the scene of
:mod:`manicast.world`, schedules what they do, renders them, adds mocap artefacts and returns
an :class:`~manicast.data.episode.Episode` in CoMaD's form (25 markers, 120 Hz, world frame) with its
annotations, plus the ground-truth event times.

As in CoMaD, most of a stirring or handover episode is **solo work** (chopping, fetching from a bowl,
scraping the board, pauses, glances), and the interactions are short, rare and abrupt:

* **Reactive stirring**: the partner stirs; the human-side person reaches into the pot about three times
  to add vegetables (sometimes hesitating half-way, sometimes with both hands, with dwell times that
  vary), and now and then starts a reach and aborts it, which is not annotated. The stirrer reacts to
  each reach by pulling the ladle back and resumes afterwards.
* **Handover**: the human-side person picks an object up and hands it to the partner about three times, at
  a different place each time; the partner reaches out to meet it, takes it and puts it down.
* **Table setting**: both move objects over the shared table all the time, often close to each other, and
  yield when the other's hand is where they want to go.

Transition windows are whole seconds, as a human annotator marks them: from a little before the reach
starts to a little after the hand is back. Long stirring interactions are sometimes annotated as two
windows (arrival, departure), as in the released files.

One module per task script, and what they share:

* :mod:`~manicast.data.synth.tasks.common`: :class:`GeneratedEpisode`, :class:`EpisodeScript`, placing
  the actors, the person's frame, annotation windows, rendering with mocap artefacts.
* :mod:`~manicast.data.synth.tasks.solo`: :class:`SoloWork`, the solo work between interactions.
* :mod:`~manicast.data.synth.tasks.stirring`: :func:`stirring_episode`.
* :mod:`~manicast.data.synth.tasks.handover`: :func:`handover_episode` and its measured timing constants.
* :mod:`~manicast.data.synth.tasks.table_setting`: :func:`table_setting_episode`.

:data:`EPISODE_SCRIPTS` maps each task name to its script. Every public name is importable from
``manicast.data.synth.tasks`` itself, as before the split.
"""

from manicast.data.synth.tasks.common import EpisodeScript, GeneratedEpisode, annotate_window
from manicast.data.synth.tasks.handover import (
    CARRY_FLOW,
    GIVER_RELEASE_S,
    GRASP_ADJUST_M,
    GRASP_TO_CARRY_S,
    HANDOFF_DRIFT_M,
    HANDOFF_DWELL_S,
    HANDOVER_MEAN_SPEED,
    RECEIVER_ONSET_S,
    handover_episode,
)
from manicast.data.synth.tasks.solo import SoloWork
from manicast.data.synth.tasks.stirring import stirring_episode
from manicast.data.synth.tasks.table_setting import table_setting_episode

#: Task name (:data:`~manicast.conventions.TASK_NAMES`) -> the script that generates its episodes.
EPISODE_SCRIPTS: dict[str, EpisodeScript] = {
    "reactive_stirring": stirring_episode,
    "handover": handover_episode,
    "table_setting": table_setting_episode,
}

__all__ = [
    "CARRY_FLOW",
    "EPISODE_SCRIPTS",
    "GIVER_RELEASE_S",
    "GRASP_ADJUST_M",
    "GRASP_TO_CARRY_S",
    "HANDOFF_DRIFT_M",
    "HANDOFF_DWELL_S",
    "HANDOVER_MEAN_SPEED",
    "RECEIVER_ONSET_S",
    "EpisodeScript",
    "GeneratedEpisode",
    "SoloWork",
    "annotate_window",
    "handover_episode",
    "stirring_episode",
    "table_setting_episode",
]
