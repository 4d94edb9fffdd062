"""The one place that imports OMPL (pinned 1.7.0).

The ``ompl==1.7.0`` wheel's ``ompl.util`` calls ``ompl.dll_loader``, which dlopens the stray
``site-packages/libompl.so`` next to the bundled ``ompl.libs/libompl-*.so.1.7.0``. Two copies
register the same static destructors and the process dies at exit (double free, exit code 134
or 139). Neutralising ``dll_loader`` before ``ompl.util`` is first imported keeps one copy.
Every other module imports ``ou``, ``ob``, ``og`` and ``ot`` from here, so a later move to
OMPL 2.x stays local to this file.
"""

from __future__ import annotations

import sys
import warnings

IMPORT_FIX_ACTIVE = "ompl.util" not in sys.modules
if not IMPORT_FIX_ACTIVE:
    warnings.warn(
        "ompl.util was imported before ompl_belief: the OMPL 1.7.0 wheel has loaded a second "
        "copy of libompl and the process may crash at exit (double free). Import ompl_belief "
        "before any ompl module.",
        RuntimeWarning,
        stacklevel=2,
    )

import ompl  # noqa: E402

ompl.dll_loader = lambda lib, path: None

from ompl import base as ob  # noqa: E402
from ompl import geometric as og  # noqa: E402
from ompl import tools as ot  # noqa: E402
from ompl import util as ou  # noqa: E402

__all__ = ["ob", "og", "ot", "ou", "IMPORT_FIX_ACTIVE", "mapped_libompl"]


def mapped_libompl() -> list:
    """Paths of the distinct ``libompl`` shared objects mapped into this process (Linux)."""
    try:
        with open("/proc/self/maps") as fh:
            return sorted({line.split()[-1] for line in fh if "libompl" in line})
    except OSError:
        return []
