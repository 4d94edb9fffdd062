"""PyTorch ``Dataset`` over a stored belief-path dataset (needs the optional ``torch``)."""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

try:
    import torch
    from torch.utils.data import Dataset
except ImportError as exc:  # pragma: no cover - exercised only without torch
    raise ImportError(
        "BeliefPathDataset needs PyTorch: pip install 'ompl-belief[learning]' (or pip install torch)"
    ) from exc

from ..learning.encoding import CHANNELS, GRID_DEFAULT, channels_for
from .loader import load_records, render_record

__all__ = ["BeliefPathDataset"]


class BeliefPathDataset(Dataset):
    """Images rendered on the fly from the compact stored format.

    Parameters
    ----------
    root : str
        Dataset directory (with ``manifest.json``).
    split : str, default "train"
        Split name; every subset with that split (see :mod:`ompl_belief.dataset.loader`).
    shape : (N1, N2), default (64, 64)
        Render resolution (any size; nothing is stored rendered).
    family : str, optional
        Only this scene family.
    cache : bool, default False
        Keep rendered pairs in memory (about ``16 N1 N2`` bytes per example).
    verify : bool, default True
        Check shard hashes against the manifest when loading.
    label_min_radius : float, default 0
        Optional ellipse-size floor for the label (workspace units), see
        :func:`ompl_belief.learning.encoding.label_tube`.
    channels : default ``("O", "T", "I")``
        Input channels; ``CHANNELS_ALPHA`` adds the information weight ``A`` (bits) of each
        example (see :mod:`ompl_belief.learning.encoding`).

    Items
    -----
    ``(x, y)``: ``x`` float32 tensor ``(C, N1, N2)`` with channels O, T, I [, A] and ``y`` float32
    tensor ``(1, N1, N2)`` with the 0/1 tube label; axis 1 (of ``x``) is the x coordinate.
    """

    def __init__(self, root: str, split: str = "train", shape: Sequence[int] = GRID_DEFAULT,
                 family: Optional[str] = None, cache: bool = False, verify: bool = True,
                 label_min_radius: float = 0.0, channels=CHANNELS):
        self.root = root
        self.split = split
        self.family = family
        self.shape = (int(shape[0]), int(shape[1]))
        self.label_min_radius = float(label_min_radius)
        self.channels = channels_for(channels)
        self.records = load_records(root, split, family, verify)
        self._cache = {} if cache else None

    def __len__(self) -> int:
        return len(self.records)

    def render(self, i: int) -> Tuple[np.ndarray, np.ndarray]:
        """Numpy ``(C, N1, N2)`` input and ``(N1, N2)`` label of example ``i``."""
        return render_record(self.records[i], self.shape, self.label_min_radius, self.channels)

    def __getitem__(self, i: int):
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} examples")
        if self._cache is not None and i in self._cache:
            return self._cache[i]
        x, y = self.render(i)
        item = (torch.from_numpy(x), torch.from_numpy(y[None]))
        if self._cache is not None:
            self._cache[i] = item
        return item
