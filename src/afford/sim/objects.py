"""Procedural tea-set objects (MJCF bodies built from primitives).

Every object body has its origin at the centre of its base, z up. Affordance and
tool frames are named sites (see ``AFFORDANCE_SITES``/``TOOL_SITES``); their axes:

* ``cup_handle``: middle of the handle's outer bar; x radially outward, z up.
  Grasp: fingers close along y (tangential), gripper pointing down.
* ``cup_center``: centre of the cup opening (rim height on the axis); z up.
* ``cup_base``: centre of the cup's bottom; z up (used to place the cup).
* ``saucer_center``: centre of the saucer's top face; z up.
* ``teapot_handle``: middle of the teapot handle bar; x radially outward (away
  from the spout), z up.
* ``teapot_spout`` (tool): spout tip; x along the pour axis, from the full pot's tea
  surface (on its axis) up to the tip, z in the pot's vertical plane through the spout
  (``pour_axis_elevation``). Tea reaches the tip as x turns horizontal: a pour tilts from there.
* ``teapot_base``: centre of the teapot's base.
* ``bowl_center``: centre of the sugar bowl opening (rim height); z up.
* ``spoon_handle``: the spoon's grasp point; x along the shaft toward the scoop,
  z normal to the spoon's flat side.
* ``spoon_scoop`` (tool): centre of the scoop; same axes as ``spoon_handle``.

Variants: ``cup_params(k)`` (k = 0..CUP_VARIANTS-1) and ``teapot_params(j)`` give
deterministic geometry that differs in size, proportions and handle/spout placement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afford.sim.markers import MARKERS, marker_geom_name
from afford.sim.mjcf import vec

OBJ_CONTYPE = 2
OBJ_CONAFFINITY = 1 | 2 | 4
CUP_VARIANTS = 12
TEAPOT_VARIANTS = 4


@dataclass(frozen=True)
class CupParams:
    radius: float  # outer radius of the wall
    height: float
    wall: float
    handle_offset: float  # wall to the centre of the outer bar
    handle_height: float  # length of the vertical bar
    handle_z: float  # height of the handle's middle above the base
    handle_thick: float
    mass: float
    rgba: tuple


@dataclass(frozen=True)
class TeapotParams:
    radius: float
    height: float
    handle_offset: float
    handle_height: float
    handle_z: float
    handle_thick: float
    spout_z: float  # where the spout leaves the body
    spout_len: float
    spout_angle: float  # elevation of the spout axis, radians
    capacity_ml: float
    mass: float
    rgba: tuple


def cup_params(k: int) -> CupParams:
    if not isinstance(k, (int, np.integer)) or not 0 <= k < CUP_VARIANTS:
        raise ValueError(f"cup must be an int in [0, {CUP_VARIANTS - 1}], got {k!r}")
    if k == 0:
        return CupParams(0.040, 0.075, 0.004, 0.030, 0.040, 0.040, 0.010, 0.20,
                         (0.95, 0.95, 0.9, 1))
    rng = np.random.default_rng(1000 + int(k))  # fixed per variant
    radius = rng.uniform(0.034, 0.046)
    height = rng.uniform(0.062, 0.092)
    hh = rng.uniform(0.030, min(0.048, height - 0.022))
    hz = rng.uniform(hh / 2 + 0.012, height - hh / 2 - 0.008)
    hue = rng.uniform(0.2, 1.0, size=3)
    return CupParams(radius, height, 0.004, rng.uniform(0.026, 0.036), hh, hz,
                     rng.uniform(0.008, 0.012), rng.uniform(0.15, 0.28), (*hue, 1.0))


def teapot_params(j: int) -> TeapotParams:
    if not isinstance(j, (int, np.integer)) or not 0 <= j < TEAPOT_VARIANTS:
        raise ValueError(f"teapot must be an int in [0, {TEAPOT_VARIANTS - 1}], got {j!r}")
    table = (
        TeapotParams(0.065, 0.110, 0.040, 0.065, 0.065, 0.012, 0.035, 0.090,
                     np.radians(40), 600.0, 0.80, (0.55, 0.75, 0.85, 1)),
        TeapotParams(0.058, 0.125, 0.036, 0.070, 0.070, 0.011, 0.030, 0.100,
                     np.radians(48), 550.0, 0.75, (0.85, 0.55, 0.45, 1)),
        TeapotParams(0.072, 0.100, 0.045, 0.058, 0.058, 0.013, 0.040, 0.080,
                     np.radians(35), 700.0, 0.90, (0.45, 0.65, 0.4, 1)),
        TeapotParams(0.062, 0.115, 0.032, 0.062, 0.068, 0.012, 0.025, 0.105,
                     np.radians(44), 600.0, 0.80, (0.8, 0.8, 0.5, 1)),
    )
    return table[int(j)]


def _ring(name: str, r_out: float, wall: float, z0: float, z1: float, n: int,
          rgba, cls: str) -> str:
    """A cylindrical wall from ``n`` boxes (hollow, so liquids and spoons fit)."""
    parts = []
    half_chord = r_out * np.sin(np.pi / n) * 1.08
    rc = r_out - wall / 2
    for i in range(n):
        a = 2 * np.pi * i / n
        parts.append(
            f'<geom name="{name}_wall{i}" class="{cls}" type="box" '
            f'pos="{vec([rc * np.cos(a), rc * np.sin(a), (z0 + z1) / 2])}" '
            f'euler="0 0 {a:.8g}" size="{vec([wall / 2, half_chord, (z1 - z0) / 2])}" '
            f'rgba="{vec(rgba)}"/>'
        )
    return "".join(parts)


def object_defaults() -> str:
    return f"""
    <default class="obj">
      <geom contype="{OBJ_CONTYPE}" conaffinity="{OBJ_CONAFFINITY}" friction="0.9 0.005 0.0001"
            condim="3" solref="0.004 1" density="900"/>
    </default>
    <default class="vis">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>"""


def _handle(prefix: str, r_wall: float, offset: float, hh: float, hz: float, thick: float,
            rgba, direction: float) -> str:
    """C-shaped handle: two struts from the wall and an outer vertical bar.
    ``direction`` is +1 for +x, -1 for -x."""
    s = direction
    x_bar = s * (r_wall + offset)
    strut_len = offset + thick / 2
    x_strut = s * (r_wall - 0.003 + strut_len / 2)
    top, bot = hz + hh / 2 - thick / 2, hz - hh / 2 + thick / 2
    c = vec(rgba)
    return (
        f'<geom name="{prefix}_handle_bar" class="obj" type="box" pos="{vec([x_bar, 0, hz])}" '
        f'size="{vec([thick / 2, thick / 2, hh / 2])}" rgba="{c}"/>'
        f'<geom name="{prefix}_handle_top" class="obj" type="box" pos="{vec([x_strut, 0, top])}" '
        f'size="{vec([strut_len / 2 + 0.0015, thick / 2, thick / 2])}" rgba="{c}"/>'
        f'<geom name="{prefix}_handle_bot" class="obj" type="box" pos="{vec([x_strut, 0, bot])}" '
        f'size="{vec([strut_len / 2 + 0.0015, thick / 2, thick / 2])}" rgba="{c}"/>'
    )


# Marker plates are 1 mm thick and float this far off the wall: clear of the ring's
# neighbouring boxes, whose corners stand up to 0.24 mm proud of a face's plane.
MARKER_STANDOFF = 0.0006
MARKER_THICK = 0.001


def _wall_markers(obj: str, materials: dict[int, str] | None, radius: float, z: float,
                  plate: float) -> str:
    """Flat visual plates (``plate`` across, 1 mm thick) carrying ``obj``'s markers on
    a vertical wall of ``radius``, centred at height ``z``, at the azimuths of
    ``MARKERS[obj]``. Plate frame: z out of the wall, x along the wall (toward
    increasing azimuth), y up. Visual only (class ``vis``: no contacts, no mass)."""
    out = []
    for mid, azimuth in MARKERS[obj] if materials else ():
        a = np.radians(azimuth)
        n = np.array([np.cos(a), np.sin(a), 0.0])
        out.append(
            f'<geom name="{marker_geom_name(obj, mid)}" class="vis" type="box" '
            f'material="{materials[mid]}" '
            f'pos="{vec((radius + MARKER_STANDOFF + MARKER_THICK / 2) * n + [0, 0, z])}" '
            f'xyaxes="{vec([-n[1], n[0], 0, 0, 0, 1])}" '
            f'size="{vec([plate / 2, plate / 2, MARKER_THICK / 2])}"/>'
        )
    return "".join(out)


def cup_body(p: CupParams, pos, yaw: float, markers: dict[int, str] | None) -> str:
    """The cup; ``markers`` maps marker id -> material name (None: no markers)."""
    rgba = p.rgba
    n = 14
    inner = p.radius - p.wall
    mass_geoms = (
        f'<geom name="cup_bottom" class="obj" type="cylinder" pos="0 0 0.003" '
        f'size="{p.radius - 0.002:.6g} 0.003" rgba="{vec(rgba)}"/>'
        + _ring("cup", p.radius, p.wall, 0.004, p.height, n, rgba, "obj")
        + _handle("cup", p.radius, p.handle_offset, p.handle_height, p.handle_z,
                  p.handle_thick, rgba, +1.0)
    )
    # one plate per marker on the wall's faces, half way up, none on the handle side
    mk = _wall_markers("cup", markers, p.radius, p.height / 2, min(0.8 * p.height, 0.03))
    return f"""
    <body name="cup" pos="{vec(pos)}" euler="0 0 {yaw:.8g}">
      <freejoint name="cup_free"/>
      <inertial pos="0 0 {p.height * 0.4:.6g}" mass="{p.mass:.6g}"
                diaginertia="{vec([p.mass * (p.radius ** 2 / 2 + p.height ** 2 / 12)] * 2 + [p.mass * p.radius ** 2])}"/>
      {mass_geoms}{mk}
      <site name="cup_handle" pos="{vec([p.radius + p.handle_offset, 0, p.handle_z])}" size="0.003"/>
      <site name="cup_center" pos="0 0 {p.height:.6g}" size="0.003"/>
      <site name="cup_base" pos="0 0 0" size="0.003"/>
      <geom name="cup_tea" class="vis" type="cylinder" pos="0 0 0.006" size="{inner - 0.001:.6g} 0.0005"
            rgba="0.55 0.3 0.1 0"/>
    </body>"""


SAUCER_RADIUS = 0.09
SAUCER_THICK = 0.010


def saucer_body(pos, yaw: float, markers: dict[int, str] | None) -> str:
    mk = ""
    if markers:
        ((mid, _),) = MARKERS["saucer"]
        mk = (f'<geom name="{marker_geom_name("saucer", mid)}" class="vis" type="box" '
              f'material="{markers[mid]}" '
              f'pos="{vec([SAUCER_RADIUS + 0.016, 0, 0.0008])}" size="0.014 0.014 0.0008"/>'
              f'<geom class="vis" type="box" pos="{vec([SAUCER_RADIUS + 0.008, 0, 0.0005])}" '
              f'size="0.012 0.006 0.0005" rgba="0.9 0.9 0.9 1"/>')
    return f"""
    <body name="saucer" pos="{vec(pos)}" euler="0 0 {yaw:.8g}">
      <freejoint name="saucer_free"/>
      <geom name="saucer_plate" class="obj" type="cylinder" pos="0 0 {SAUCER_THICK / 2}"
            size="{SAUCER_RADIUS} {SAUCER_THICK / 2}" mass="0.15" rgba="0.93 0.93 0.88 1"/>
      {mk}
      <site name="saucer_center" pos="0 0 {SAUCER_THICK}" size="0.003"/>
    </body>"""


def spout_root(p: TeapotParams) -> np.ndarray:
    """Where the spout's axis starts, inside the teapot's wall, in its body frame."""
    return np.array([p.radius - 0.01, 0.0, p.spout_z + 0.01])


def spout_direction(p: TeapotParams) -> np.ndarray:
    """The unit vector along the spout, root to tip, in the teapot's body frame (the way
    poured tea leaves it)."""
    return np.array([np.cos(p.spout_angle), 0.0, np.sin(p.spout_angle)])


def spout_tip(p: TeapotParams) -> np.ndarray:
    """The spout's tip in the teapot's body frame (origin: the base's centre)."""
    return spout_root(p) + p.spout_len * spout_direction(p)


def pour_axis_elevation(p: TeapotParams) -> float:
    """Radians above the pot's horizontal of the line from the full pot's tea surface (on
    its axis) to the spout's tip: the tilt at which tea reaches the tip. A frame along the
    spout instead (35-48 deg over the variants, against 22-29 deg for this line) made one
    demonstrated tilt pour teapot 2 30% slower than teapot 0, and a frame with the pot's
    own axes teapot 1 too slowly to fill the cup."""
    tip = spout_tip(p)
    surface = p.capacity_ml * 1e-6 / (np.pi * p.radius**2)
    return float(np.arctan2(tip[2] - surface, tip[0]))


def teapot_body(p: TeapotParams, pos, yaw: float, markers: dict[int, str] | None) -> str:
    c = vec(p.rgba)
    tip = spout_tip(p)
    spout = (f'<geom name="teapot_spout_g" class="obj" type="capsule" '
             f'fromto="{vec(spout_root(p))} {vec(tip)}" size="0.009" rgba="{c}"/>')
    # 40 mm plates around the body, 45% up, none on the spout or the handle side
    mk = _wall_markers("teapot", markers, p.radius, p.height * 0.45, 0.04)
    # The spout tool frame's x is the pour axis, not the spout's (docs/sim.md, "The
    # teapot's pour axis"): a policy that follows the demonstrated tool path then tilts
    # every pot as far past the tilt where its tea reaches the tip.
    e = pour_axis_elevation(p)
    spout_quat = [np.cos(-e / 2), 0.0, np.sin(-e / 2), 0.0]
    return f"""
    <body name="teapot" pos="{vec(pos)}" euler="0 0 {yaw:.8g}">
      <freejoint name="teapot_free"/>
      <inertial pos="0 0 {p.height * 0.4:.6g}" mass="{p.mass:.6g}"
                diaginertia="{vec([p.mass * (p.radius ** 2 / 4 + p.height ** 2 / 12)] * 2 + [p.mass * p.radius ** 2 / 2])}"/>
      <geom name="teapot_pot" class="obj" type="cylinder" pos="0 0 {p.height / 2:.6g}"
            size="{p.radius:.6g} {p.height / 2:.6g}" rgba="{c}"/>
      <geom name="teapot_lid" class="obj" type="cylinder" pos="0 0 {p.height + 0.008:.6g}"
            size="{p.radius * 0.6:.6g} 0.008" rgba="{c}"/>
      {spout}
      {_handle("teapot", p.radius, p.handle_offset, p.handle_height, p.handle_z, p.handle_thick, p.rgba, -1.0)}
      {mk}
      <site name="teapot_handle" pos="{vec([-(p.radius + p.handle_offset), 0, p.handle_z])}"
            euler="0 0 3.14159265359" size="0.003"/>
      <site name="teapot_spout" pos="{vec(tip)}" quat="{vec(spout_quat)}" size="0.003"/>
      <site name="teapot_base" pos="0 0 0" size="0.003"/>
    </body>"""


BOWL_RADIUS = 0.058
BOWL_HEIGHT = 0.042
BOWL_SUGAR_Z = 0.028


def bowl_body(pos, yaw: float, markers: dict[int, str] | None) -> str:
    rgba = (0.85, 0.8, 0.95, 1)
    mk = ""
    if markers:
        ((mid, _),) = MARKERS["bowl"]
        mk = (f'<geom name="{marker_geom_name("bowl", mid)}" class="vis" type="box" '
              f'material="{markers[mid]}" '
              f'pos="{vec([-BOWL_RADIUS - 0.0006, 0, BOWL_HEIGHT / 2])}" euler="0 -1.5707963 0" '
              f'size="0.016 0.016 0.0005"/>')
    return f"""
    <body name="bowl" pos="{vec(pos)}" euler="0 0 {yaw:.8g}">
      <freejoint name="bowl_free"/>
      <geom name="bowl_bottom" class="obj" type="cylinder" pos="0 0 0.004"
            size="{BOWL_RADIUS - 0.002} 0.004" mass="0.15" rgba="{vec(rgba)}"/>
      {_ring("bowl", BOWL_RADIUS, 0.005, 0.006, BOWL_HEIGHT, 12, rgba, "obj")}
      <geom name="bowl_sugar" class="vis" type="cylinder" pos="0 0 {BOWL_SUGAR_Z / 2}"
            size="{BOWL_RADIUS - 0.006} {BOWL_SUGAR_Z / 2 - 0.001}" rgba="1 1 1 1"/>
      {mk}
      <site name="bowl_center" pos="0 0 {BOWL_HEIGHT}" size="0.003"/>
    </body>"""


SPOON_SCOOP_X = 0.125
SPOON_THICK = 0.008
# The teaspoon starts standing in the sugar bowl, as in the paper's T6 ("pick up the
# teaspoon with sugar"): scoop buried in the sugar near the far wall, shaft leaning
# over the near rim, handle outside the bowl where a top-down grasp clears the rim.
SPOON_REST_PITCH = np.radians(22.0)  # scoop lower than the handle
SPOON_REST_SCOOP_OFFSET = 0.02  # scoop centre from the bowl axis, toward the far wall
SPOON_REST_SCOOP_Z = 0.024  # scoop site height above the bowl's base (sugar at 0.028)


def spoon_rest_pose(bowl_x: float, bowl_y: float, heading: float) -> np.ndarray:
    """World pose (4x4) of the spoon's body (grasp point) standing in the bowl with
    its scoop toward ``heading`` (yaw, radians); the bowl's base is on the table."""
    c, s = np.cos(heading), np.sin(heading)
    cp, sp = np.cos(SPOON_REST_PITCH), np.sin(SPOON_REST_PITCH)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])  # +pitch tips x downward
    R = Rz @ Ry
    p_scoop = np.array([bowl_x + SPOON_REST_SCOOP_OFFSET * c, bowl_y + SPOON_REST_SCOOP_OFFSET * s,
                        SPOON_REST_SCOOP_Z])
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p_scoop - R @ np.array([SPOON_SCOOP_X, 0.0, 0.002])
    return X


def spoon_body(pos, yaw: float) -> str:
    """Teaspoon; body origin = grasp point, x toward the scoop."""
    rgba = "0.75 0.75 0.78 1"
    return f"""
    <body name="spoon" pos="{vec(pos)}" euler="0 0 {yaw:.8g}">
      <freejoint name="spoon_free"/>
      <geom name="spoon_shaft" class="obj" type="box" pos="0.03 0 0"
            size="0.06 0.006 {SPOON_THICK / 2}" mass="0.025" rgba="{rgba}"/>
      <geom name="spoon_bowl" class="obj" type="box" pos="{SPOON_SCOOP_X} 0 -0.001"
            size="0.018 0.013 0.003" mass="0.012" rgba="{rgba}"/>
      <geom name="spoon_sugar" class="vis" type="box" pos="{SPOON_SCOOP_X} 0 0.003"
            size="0.012 0.009 0.002" rgba="1 1 1 0"/>
      <site name="spoon_handle" pos="0 0 0" size="0.003"/>
      <site name="spoon_scoop" pos="{SPOON_SCOOP_X} 0 0.002" size="0.003"/>
    </body>"""


AFFORDANCE_SITES = (
    "cup_handle", "cup_center", "cup_base", "saucer_center", "teapot_handle",
    "teapot_base", "bowl_center", "spoon_handle",
)
TOOL_SITES = ("teapot_spout", "spoon_scoop")
