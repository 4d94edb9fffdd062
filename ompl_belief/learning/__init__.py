"""Learning components: the O/T/I image encoding of a problem and the tube label of a path.

See :mod:`ompl_belief.learning.encoding` for the grid and axis convention
(``image[i, j]`` is the workspace point ``(x = i / (N1 - 1), y = j / (N2 - 1))``).
"""

from .encoding import (
    ENCODING_VERSION,
    GRID_DEFAULT,
    CHANNELS,
    encode_problem,
    grid_points,
    label_tube,
)

__all__ = [
    "ENCODING_VERSION",
    "GRID_DEFAULT",
    "CHANNELS",
    "encode_problem",
    "grid_points",
    "label_tube",
]
