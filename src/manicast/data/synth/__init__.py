"""Embedded default data: generated two-person CoMaD-format episodes and a pre-training motion corpus.

Modules:

* the world frame and the scene geometry: :mod:`manicast.world` (shared with the planning tasks);
* :mod:`~manicast.data.synth.anthropometry`: bodies and motor styles;
* :mod:`~manicast.data.synth.motion`: minimum-jerk sub-movements, Fitts timing, sway, periodic work;
* :mod:`~manicast.data.synth.body`: posture, arm IK and the 25 markers;
* :mod:`~manicast.data.synth.mocap`: marker noise and dropouts;
* :mod:`~manicast.data.synth.actor`: scripted people;
* :mod:`~manicast.data.synth.tasks`: the three CoMaD tasks, one episode-script module each;
* :mod:`~manicast.data.synth.corpus`: the single-person pre-training corpus;
* :mod:`~manicast.data.synth.generate`: the top-level generators;
* :mod:`~manicast.data.synth.realism`: the realism statistics of ``manicast data compare``;
* :mod:`~manicast.data.synth.forecastability`: its forecastability statistics (onset AUC, trunk and
  shoulder lead, still-history share, CUR/CVM error at 1 s), per task.

Parameters and their sources: ``docs/generator.md``.
"""

from manicast.data.synth.generate import (
    generate_corpus,
    generate_dataset,
    generate_episode,
    generate_episodes,
    participants,
)
from manicast.data.synth.tasks import EPISODE_SCRIPTS, GeneratedEpisode

__all__ = [
    "EPISODE_SCRIPTS",
    "GeneratedEpisode",
    "generate_corpus",
    "generate_dataset",
    "generate_episode",
    "generate_episodes",
    "participants",
]
