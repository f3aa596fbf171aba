"""ArUco marker textures (cv2.aruco DICT_4X4_50) for the tea-set objects.

Each marker image gets a white quiet zone of one cell so detectors find its border
on any object colour. The ids and sizes are the single source of truth used by the
scene builder and by ``TeaWorld.marker_layout()``.
"""

from __future__ import annotations

import numpy as np

MARKER_DICT = "DICT_4X4_50"
# object -> (marker id, printed side length of the black square in metres)
MARKERS = {
    "cup": (1, None),  # side depends on the cup variant; see scene
    "saucer": (2, 0.028 * 6 / 8),
    "teapot": (3, 0.040 * 6 / 8),
    "bowl": (4, 0.032 * 6 / 8),
}
_PIXELS_PER_CELL = 16


def marker_png(marker_id: int) -> bytes:
    """PNG bytes of marker ``marker_id`` with a one-cell white border (6x6 cells +
    border = 8 cells across, so the black square is 6/8 of the texture width)."""
    import cv2  # only to draw the textures: the physics loads without OpenCV

    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    inner = 6 * _PIXELS_PER_CELL
    img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), inner)
    img = cv2.copyMakeBorder(img, _PIXELS_PER_CELL, _PIXELS_PER_CELL, _PIXELS_PER_CELL,
                             _PIXELS_PER_CELL, cv2.BORDER_CONSTANT, value=255)
    rgb = np.repeat(img[:, :, None], 3, axis=2)
    ok, buf = cv2.imencode(".png", rgb)
    if not ok:
        raise RuntimeError(f"could not encode ArUco marker {marker_id}")
    return buf.tobytes()
