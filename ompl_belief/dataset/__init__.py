"""Belief-path datasets: generation (RI-RRT* labels), the ``ompl-belief/dataset@1`` storage
format, loading (plain records and a PyTorch ``Dataset``), ``stats`` and ``show``.

See :mod:`ompl_belief.dataset.format` for the on-disk specification,
:mod:`ompl_belief.dataset.generate` for seeding and resumability and
:mod:`ompl_belief.dataset.loader` for splits. ``BeliefPathDataset`` is imported lazily (it
needs PyTorch).
"""

import os as _os

from .format import FORMAT, CorruptShardError, DatasetError
from .generate import FAMILIES, generate, scene_seeds
from .report import show, stats
from .loader import Example, list_splits, load_examples, load_records, render_record

#: The dataset shipped inside the package (``belief-paths-v1``, see its ``DATACARD.md``).
PACKAGED_DATASET_DIR = _os.path.join(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__))),
                                     "data", "belief-paths-v1")

__all__ = [
    "PACKAGED_DATASET_DIR",
    "FORMAT",
    "FAMILIES",
    "DatasetError",
    "CorruptShardError",
    "generate",
    "scene_seeds",
    "load_examples",
    "load_records",
    "render_record",
    "list_splits",
    "Example",
    "BeliefPathDataset",
    "stats",
    "show",
    "add_dataset_commands",
]


def __getattr__(name):
    if name == "BeliefPathDataset":
        from .torch_dataset import BeliefPathDataset

        return BeliefPathDataset
    if name == "add_dataset_commands":
        from .cli import add_dataset_commands

        return add_dataset_commands
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
