"""One seed for every random number generator the package uses."""

from __future__ import annotations

import random

import numpy as np

from ._ompl import ou

__all__ = ["seed_everything"]

_OMPL_SEEDED = []


def seed_everything(seed: int) -> None:
    """Seed OMPL's global RNG, Python's ``random``, numpy's legacy global RNG and, when it is
    installed, torch.

    OMPL ignores seed 0 and can only be seeded before its first RNG exists (any sampler,
    planner or goal creates one), so ``seed`` must be a positive integer and this must run
    before the first ``SpaceInformation``/planner is built in the process. A second call with
    a different seed raises, because OMPL would silently keep the first one.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed <= 0:
        raise ValueError(f"seed must be a positive integer (OMPL ignores 0), got {seed!r}")
    seed = int(seed)
    if _OMPL_SEEDED and _OMPL_SEEDED[0] != seed:
        raise RuntimeError(
            f"OMPL's RNG was already seeded with {_OMPL_SEEDED[0]} in this process and cannot be "
            "re-seeded; run each seed in its own process (see ompl_belief.planning.plan)"
        )
    if not _OMPL_SEEDED:
        ou.RNG.setSeed(seed)
        if ou.RNG.getSeed() != seed:
            raise RuntimeError(
                "OMPL's RNG was created before seed_everything was called, so the seed did not "
                "take effect; call seed_everything first in the process"
            )
        _OMPL_SEEDED.append(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:
        return
    torch.manual_seed(seed)
