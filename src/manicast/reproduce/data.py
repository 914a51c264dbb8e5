"""Stage 1, data: the generated CoMaD-format episodes and the single-person pre-training corpus.

Writes ``OUT/data/comad/`` (the three tasks, the release's layout and splits) and
``OUT/data/corpus/`` (the role AMASS plays; not with ``--corpus`` alone); its record is
``OUT/stages/data.json`` (:class:`~manicast.reproduce.records.DataOutput`).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from manicast.reproduce.records import DataOutput, RunInputs

logger = logging.getLogger(__name__)

#: The stage's name in the report's timing table.
TIMING = "generate data"


def run_data(out: Path, inputs: RunInputs, progress: bool = False) -> DataOutput:
    """Generate the episodes and (unless Base reads only real corpora) the corpus under ``out/data``.

    Args:
        out: the run directory.
        inputs: the run's profile (seed, data scale, corpus hours) and real motion.
        progress: show progress bars.
    """
    from manicast.data.synth.generate import generate_corpus, generate_dataset

    profile, real = inputs.profile, inputs.real
    t0 = time.perf_counter()
    comad = generate_dataset(
        out / "data" / "comad", seed=profile.seed, quick=profile.quick_data, progress=progress
    )
    corpus = (
        generate_corpus(
            out / "data" / "corpus", hours=profile.corpus_hours, seed=profile.seed, progress=progress
        )
        if not real.corpus or real.with_generated
        else None
    )
    return DataOutput(comad, corpus, {TIMING: time.perf_counter() - t0})
