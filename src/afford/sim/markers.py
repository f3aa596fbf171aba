"""ArUco marker textures (cv2.aruco DICT_4X4_50) for the tea-set objects.

Each marker image gets a white quiet zone of one cell so detectors find its border
on any object colour. The ids and where each marker sits are the single source of
truth used by the scene builder (``objects.py``) and by ``TeaWorld.marker_layout()``.

The cup and the teapot stand at any yaw (T1 and T3 turn them by their handles), so a
single marker on one side faces away from every camera in some episodes. They carry
several markers around their walls instead, at azimuths that leave the handle (and
the teapot's spout) free; the tracker fuses whichever of them it sees
(``afford.perception.tracker``). The saucer (symmetric) and the bowl (its yaw stays in
the demonstrated range) keep one marker each.
"""

from __future__ import annotations

import numpy as np

MARKER_DICT = "DICT_4X4_50"
# The texture is 8 cells across (6 cells of marker + one white cell each side): the
# printed black square is 6/8 of the plate carrying it.
BLACK_FRACTION = 6 / 8
# object -> ((marker id, azimuth about the object's z axis in degrees, 0 = the
# object's +x), ...); azimuth None = the object's one marker spot (saucer tab, bowl
# wall), placed in objects.py.
#
# Cup: handle at 0 deg. Its wall is a 14-sided ring of boxes (objects._ring), so each
# flat plate sits on a box face, at multiples of 360/14 deg: 2, 5, 7, 9 and 12 faces
# from the handle (51-77 deg apart: every horizontal view direction is within 39 deg
# of a marker's normal, except toward the handle, where the nearest two are 51 deg
# off; the front camera still finds them there at 1280x960). Neighbouring 30 mm
# plates stay apart on the smallest cup (34 mm radius) and clear the handle's struts.
# Marker 1 (180 deg, opposite the handle) is the cup's original marker.
_CUP_FACE = 360.0 / 14
# Teapot: spout at 0 deg, handle at 180 deg; markers every 45 deg in between (its body
# is a smooth cylinder). Marker 3 (270 deg, the -y side) is the teapot's original one.
MARKERS = {
    "cup": ((1, 7 * _CUP_FACE), (5, 2 * _CUP_FACE), (6, 5 * _CUP_FACE), (7, 9 * _CUP_FACE),
            (8, 12 * _CUP_FACE)),
    "saucer": ((2, None),),
    "teapot": ((3, 270.0), (9, 45.0), (10, 90.0), (11, 135.0), (12, 225.0), (13, 315.0)),
    "bowl": ((4, None),),
}
_PIXELS_PER_CELL = 16


def marker_geom_name(obj: str, marker_id: int) -> str:
    """Name of the visual plate geom that carries marker ``marker_id`` on ``obj``."""
    return f"{obj}_marker{int(marker_id)}"


def marker_ids() -> list[int]:
    """Every marker id in the scene (each id is used once)."""
    return [mid for placements in MARKERS.values() for mid, _ in placements]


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
