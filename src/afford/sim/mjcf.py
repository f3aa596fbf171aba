"""Numbers as MJCF attributes: what the scene, the objects and the Panda model share."""

from __future__ import annotations

import numpy as np


def vec(v, digits: int = 8) -> str:
    """``v`` (a number or an array of any shape) as space-separated numbers with ``digits``
    significant digits, as an MJCF attribute wants them (``"0.1 0 0.25"``)."""
    return " ".join(f"{float(x):.{digits}g}" for x in np.ravel(v))
