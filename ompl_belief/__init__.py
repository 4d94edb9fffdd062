"""ompl-belief: Gaussian belief-space planning for minimum-sensing navigation on OMPL."""

from . import _ompl  # noqa: F401  (must come first: fixes the OMPL 1.7.0 double libompl load)

__version__ = "0.1.0"
