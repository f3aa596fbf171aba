"""``TeaPhysics``: the tea-serving scene's physics, and nothing about tasks.

It places objects (``reset_scene`` from a layout sample, ``place_object``), advances
one 10 Hz control tick per ``step`` (the end-effector (TCP) pose target is
interpolated from the previous target over the tick and tracked by the
operational-space controller at the physics rate, 500 Hz) and returns that tick's
failure flags, observes and renders. Grasps, tea, sugar and stirring are simulated
here; what counts as a sub-task's success is its module's ``success`` (``afford.sim.subtasks``), and episodes
(reset with staging, sub-task starts, the event log, outcomes) are
``afford.sim.episode.TeaWorld``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from afford import panda
from afford.frames import check_pose, make_pose, so3
from afford.sim import objects as ob
from afford.sim.catalog import CONTROL_DT, EVENT_NAMES
from afford.sim.controller import OSCController
from afford.sim.layouts import Layout
from afford.sim.markers import BLACK_FRACTION, MARKER_DICT, MARKERS, marker_geom_name
from afford.sim.scene import BASE_JOINTS, CAMERAS, GRASPABLE, N_DROPS, PHYSICS_DT, build_scene

SUBSTEPS = int(round(CONTROL_DT / PHYSICS_DT))  # for the default physics_dt
MONITOR_HZ = 100.0  # contact/event checks per simulated second
DROP_SPEED = 0.8  # m/s downward while not held: falling, not being placed
TIP_ANGLE = np.radians(45)
MAX_LIN_SPEED = 1.0  # m/s
MAX_ANG_SPEED = 2.0  # rad/s
SPOUT_AREA = np.pi * 0.006**2
SPOUT_CD = 0.8
UPRIGHT_OBJECTS = ("cup", "saucer", "teapot", "bowl")


@dataclass
class Observation:
    t: float
    X_WE: np.ndarray
    gripper: float
    q: np.ndarray
    X_WB: np.ndarray
    affordances: dict
    tools: dict
    images: dict = field(default_factory=dict)
    task: str = ""
    # what a teleoperator sees besides poses: tea level, sugar on the spoon, stirring
    scene: dict = field(default_factory=dict)


def _quat_from_matrix(R) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class TeaPhysics:
    """The tea-serving scene's physics. See ``docs/sim.md`` for the full interface."""

    def __init__(self, cup: int = 0, teapot: int = 0, mobile_base: bool = False,
                 markers: bool = True, robot_xml: str | None = None,
                 image_size: tuple = (240, 320), physics_dt: float = PHYSICS_DT):
        self.cup_params = ob.cup_params(cup)
        self.teapot_params = ob.teapot_params(teapot)
        self.cup_variant, self.teapot_variant = int(cup), int(teapot)
        self.mobile_base = bool(mobile_base)
        self.markers = bool(markers)
        n_sub = CONTROL_DT / physics_dt if physics_dt > 0 else 0.0
        if not (np.isfinite(n_sub) and n_sub >= 10 and abs(n_sub - round(n_sub)) < 1e-9):
            raise ValueError(f"physics_dt must divide the 0.1 s control tick into >= 10 steps "
                             f"(e.g. 0.002 or 0.004), got {physics_dt!r}")
        self.physics_dt = float(physics_dt)
        self.substeps = int(round(n_sub))
        self.monitor_every = max(1, int(round(1.0 / (MONITOR_HZ * physics_dt))))
        xml, assets = build_scene(cup, teapot, markers=markers, robot_xml=robot_xml,
                                  physics_dt=physics_dt, mobile_base=self.mobile_base)
        self.model = mujoco.MjModel.from_xml_string(xml, assets)
        self.data = mujoco.MjData(self.model)
        self.image_size = tuple(image_size)
        self._renderer = None
        self._index()
        self.controller = OSCController(self.model)
        # the arm's joints in qpos and qvel (after a driven base's), as the controller finds them
        self.arm_q, self.arm_v = self.controller.arm_q, self.controller.arm
        self.layout_sample: Layout | None = None
        self._target = None  # (p, R) of the last TCP target; None until reset_scene
        self.tick = 0

    # ------------------------------------------------------------------ model
    def _index(self):
        m = self.model
        name2id = mujoco.mj_name2id
        S, B, G, J = (mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_BODY,
                      mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_JOINT)
        self.site = {n: name2id(m, S, n) for n in
                     (*ob.AFFORDANCE_SITES, *ob.TOOL_SITES, "teapot_place", "tcp", "base")}
        for n, i in self.site.items():
            if i < 0:
                raise ValueError(f"model has no site {n!r}")
        self.body = {n: name2id(m, B, n) for n in
                     ("hand", "base", "cup", "saucer", "teapot", "bowl", "spoon",
                      "place_spot")}
        self.qadr = {n: m.jnt_qposadr[name2id(m, J, f"{n}_free")]
                     for n in ("cup", "saucer", "teapot", "bowl", "spoon")}
        self.dadr = {n: m.jnt_dofadr[name2id(m, J, f"{n}_free")]
                     for n in ("cup", "saucer", "teapot", "bowl", "spoon")}
        self.finger_q = [m.jnt_qposadr[name2id(m, J, n)] for n in ("finger_left", "finger_right")]
        self.pad = (name2id(m, G, "left_pad"), name2id(m, G, "right_pad"))
        self.grasp_geoms = {
            "cup": {name2id(m, G, f"cup_handle_{p}") for p in ("bar", "top", "bot")},
            "teapot": {name2id(m, G, f"teapot_handle_{p}") for p in ("bar", "top", "bot")},
            "spoon": {name2id(m, G, "spoon_shaft")},
        }
        self.weld = {o: name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp_{o}") for o in GRASPABLE}
        self.sugar_weld = name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "sugar_holds_spoon")
        robot_bodies = set()
        for b in range(m.nbody):
            root = b
            while root != 0 and root != self.body["base"]:
                root = m.body_parentid[root]
            if root == self.body["base"]:
                robot_bodies.add(b)
        self.robot_bodies = robot_bodies
        self.robot_geom = np.array([m.geom_bodyid[g] in robot_bodies for g in range(m.ngeom)])
        self.static_geom = np.zeros(m.ngeom, bool)
        for n in ("table", "floor"):
            self.static_geom[name2id(m, G, n)] = True
        self.drop_mocap = [m.body_mocapid[name2id(m, B, f"drop{i}")] for i in range(N_DROPS)]
        if self.mobile_base:
            b0 = name2id(m, J, BASE_JOINTS[0])
            q, v = int(m.jnt_qposadr[b0]), int(m.jnt_dofadr[b0])
            self.base_q, self.base_v = slice(q, q + 3), slice(v, v + 3)
        else:
            self.base_mocap = m.body_mocapid[self.body["base"]]
        self.place_mocap = m.body_mocapid[self.body["place_spot"]]
        self.cup_tea_geom = name2id(m, G, "cup_tea")
        self.spoon_sugar_geom = name2id(m, G, "spoon_sugar")
        self.cup_inner = self.cup_params.radius - self.cup_params.wall
        self.masses = {o: float(m.body_subtreemass[self.body[o]]) for o in GRASPABLE}

    # ------------------------------------------------------------------ reset
    def reset_scene(self, sample: Layout, q0: np.ndarray):
        """Reset the physics to the layout ``sample`` with the arm at joints ``q0``
        (objects, base, the marked spot; tea in the pot, no sugar, no stirring) with the
        clock at 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.layout_sample = L = sample
        bx, by, byaw = L.base
        if self.mobile_base:
            self._base_pose = np.array([bx, by, byaw], dtype=np.float64)
            d.qpos[self.base_q] = self._base_pose
        else:
            d.mocap_pos[self.base_mocap] = [bx, by, 0.0]
            d.mocap_quat[self.base_mocap] = _yaw_quat(byaw)
        self._base_cmd = None  # (vx, vy, wz) in the base frame, or None
        self._base_goal = None
        d.qpos[self.arm_q] = q0
        d.qpos[self.finger_q] = panda.FINGER_TRAVEL
        d.ctrl[7] = panda.FINGER_TRAVEL
        for o in GRASPABLE:
            d.eq_active[self.weld[o]] = 0
        self.held = None
        # object -> world yaw its handle is to be turned toward (afford.sim.predicates.note_turn_start)
        self.turn_toward: dict[str, float] = {}
        self.place_object("cup", *L.poses["cup"])
        self.place_object("saucer", *L.poses["saucer"])
        self.place_object("teapot", *L.poses["teapot"])
        self.place_object("bowl", *L.poses["bowl"])
        self._stand_spoon_in_bowl()
        px, py, _ = L.poses["place"]
        d.mocap_pos[self.place_mocap] = [px, py, 0.0005]
        # fluids, sugar and stirring state
        self.tea_pot_ml = self.teapot_params.capacity_ml
        self.tea_in_cup_ml = 0.0
        self.tea_spilled_ml = 0.0
        self.tea_poured_ml = 0.0
        self.tea_flow_ml_s = 0.0
        self._drops_p = np.zeros((0, 3))
        self._drops_v = np.zeros((0, 3))
        self._drops_vol = np.zeros(0)
        self.sugar_loaded = False
        self.sugar_in_cup = False
        self.sugar_spilled = False
        self._scoop_dipped = False
        self.stir_angle = 0.0
        self._stir_last = None
        self.tick = 0
        mujoco.mj_forward(m, d)
        X = self.site_pose("tcp")
        self._target = (X[:3, 3].copy(), X[:3, :3].copy())
        self.controller.q_rest = np.array(q0, dtype=np.float64)
        self.controller.q_rest[6] = panda.Q_HOME[6]
        self.controller.payload_body, self.controller.payload_mass = -1, 0.0
        self._update_visuals()

    def _stand_spoon_in_bowl(self):
        """Stand the teaspoon in the sugar bowl, held there by the sugar weld."""
        d = self.data
        bx, by, _ = self.layout_sample.poses["bowl"]
        X_WS = ob.spoon_rest_pose(bx, by, self.layout_sample.poses["spoon"][2])
        a, v = self.qadr["spoon"], self.dadr["spoon"]
        d.qpos[a:a + 3] = X_WS[:3, 3]
        d.qpos[a + 3:a + 7] = _quat_from_matrix(X_WS[:3, :3])
        d.qvel[v:v + 6] = 0.0
        b = self.qadr["bowl"]  # the bowl was just placed: its pose is in qpos, not yet in xpos
        R_WB = np.zeros(9)
        mujoco.mju_quat2Mat(R_WB, d.qpos[b + 3:b + 7])
        X_WB = make_pose(R_WB.reshape(3, 3), d.qpos[b:b + 3])
        self._weld(self.sugar_weld, np.linalg.inv(X_WB) @ X_WS)

    def _weld(self, e: int, X_12: np.ndarray):
        """Switch weld ``e`` on, holding body2 at pose ``X_12`` in body1's frame."""
        # weld data: anchor (3), relpose pos (3), relpose quat (4), torquescale
        self.model.eq_data[e, 3:6] = X_12[:3, 3]
        self.model.eq_data[e, 6:10] = _quat_from_matrix(X_12[:3, :3])
        self.model.eq_data[e, 10] = 1.0
        self.data.eq_active[e] = 1

    def place_object(self, name: str, x: float, y: float, yaw: float, z: float = 0.0):
        """Teleport a free object (base-centre pose) and zero its velocity."""
        a, v = self.qadr[name], self.dadr[name]
        self.data.qpos[a:a + 3] = [x, y, z + 1e-4]
        self.data.qpos[a + 3:a + 7] = _yaw_quat(yaw)
        self.data.qvel[v:v + 6] = 0.0

    def fill_cup(self, ml: float):
        """Move ``ml`` of tea from the pot into the cup as if poured (for staging)."""
        self.tea_pot_ml -= ml
        self.tea_poured_ml += ml
        self.tea_in_cup_ml += ml

    def forward(self):
        """Recompute positions, contacts and visuals after objects were placed."""
        mujoco.mj_forward(self.model, self.data)
        self._update_visuals()

    def restart_clock(self):
        """Count time from 0 again (observations' ``t``), e.g. after staging."""
        self.tick = 0

    # ------------------------------------------------------------------ step
    def step(self, X_WE_target, gripper_cmd) -> dict:
        """One control tick toward ``X_WE_target`` (4x4 world TCP pose) with
        ``gripper_cmd`` in [0, 1] (1 = close); returns the tick's failure flags
        (``EVENT_NAMES`` -> bool)."""
        if self._target is None:
            raise RuntimeError("call reset_scene() before step()")
        X = check_pose(X_WE_target, "X_WE_target", tol=1e-4)
        try:
            g = float(gripper_cmd)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"gripper_cmd must be a number in [0, 1], got {gripper_cmd!r}") from exc
        if not np.isfinite(g) or g < -1e-9 or g > 1 + 1e-9:
            raise ValueError(f"gripper_cmd must be a number in [0, 1], got {gripper_cmd!r}")
        return self._advance(X, g)

    def _advance(self, X: np.ndarray, g: float) -> dict:
        m, d = self.model, self.data
        p0, R0 = self._target
        p1, R1 = X[:3, 3].copy(), X[:3, :3].copy()
        r = so3.rotation_error(R1, R0)  # R1 = exp(r) R0
        v_t, w_t = (p1 - p0) / CONTROL_DT, r / CONTROL_DT
        # feed-forward capped near Franka's Cartesian limits: a jumpy target is pulled
        # toward with bounded speed instead of being chased at any speed
        v_t *= min(1.0, MAX_LIN_SPEED / max(np.linalg.norm(v_t), 1e-12))
        w_t *= min(1.0, MAX_ANG_SPEED / max(np.linalg.norm(w_t), 1e-12))
        d.ctrl[7] = panda.FINGER_TRAVEL * (1.0 - g)
        flags = dict.fromkeys(EVENT_NAMES, False)
        # rest posture for the redundancy: shoulder turned toward the target
        xb, yb, yaw_b = self._base_xyyaw()
        self.controller.q_rest[0] = float(np.clip(
            (math.atan2(p1[1] - yb, p1[0] - xb) - yaw_b + np.pi) % (2 * np.pi) - np.pi,
            -2.5, 2.5))
        if g < 0.5 and self.held is not None:
            self._release()
        for k in range(self.substeps):
            s = (k + 1) / self.substeps
            p_t = p0 + s * (p1 - p0)
            R_t = so3.exp(s * r) @ R0
            d.ctrl[:7] = self.controller.torque(d, p_t, R_t, v_t, w_t)
            if self.mobile_base:
                self._move_base_step()
            mujoco.mj_step(m, d)
            if (k + 1) % self.monitor_every == 0:
                self._monitor(g, flags)
        self._target = (p1, R1)
        self._tea_tick()
        self.tick += 1
        self._update_visuals()
        return flags

    # ------------------------------------------------------------------ monitor
    def _contact_geoms(self):
        n = self.data.ncon
        c = self.data.contact
        return c.geom1[:n], c.geom2[:n]

    def _monitor(self, g: float, flags: dict):
        d = self.data
        g1, g2 = self._contact_geoms()
        # grasp: both pads touching the handle geometry of one object, gripper closing
        if g >= 0.5 and self.held is None and len(g1):
            for o, gs in self.grasp_geoms.items():
                if self._pad_touches(g1, g2, self.pad[0], gs) and \
                        self._pad_touches(g1, g2, self.pad[1], gs):
                    self._attach(o)
                    break
        if len(g1):
            rob = self.robot_geom[g1] & self.static_geom[g2] | self.robot_geom[g2] & self.static_geom[g1]
            if rob.any():
                flags["table_collision"] = True
        q = d.qpos[self.arm_q]
        if np.any(q < panda.Q_MIN + panda.JOINT_LIMIT_MARGIN) or np.any(q > panda.Q_MAX - panda.JOINT_LIMIT_MARGIN):
            flags["joint_limit_violation"] = True
        if np.any(np.abs(d.qvel[self.arm_v]) > panda.QD_MAX):  # Franka's joint velocity limits
            flags["joint_limit_violation"] = True
        for o in ("cup", "saucer", "teapot", "bowl", "spoon"):
            if o == self.held:
                continue
            vz = d.qvel[self.dadr[o] + 2]
            if vz < -DROP_SPEED:
                flags["dropped"] = True
            if o in UPRIGHT_OBJECTS and self.tilt(o) > TIP_ANGLE:
                flags["knocked_over"] = True
        self._sugar_update()

    def _pad_touches(self, g1, g2, pad: int, geoms: set) -> bool:
        for a, b in zip(g1, g2, strict=True):
            if (a == pad and b in geoms) or (b == pad and a in geoms):
                return True
        return False

    def _attach(self, o: str):
        d = self.data
        hb, obody = self.body["hand"], self.body[o]
        X_WH = make_pose(d.xmat[hb].reshape(3, 3), d.xpos[hb])
        X_WO = make_pose(d.xmat[obody].reshape(3, 3), d.xpos[obody])
        self._weld(self.weld[o], np.linalg.inv(X_WH) @ X_WO)
        if o == "spoon":
            d.eq_active[self.sugar_weld] = 0
        self.held = o
        self.controller.payload_body, self.controller.payload_mass = obody, self.masses[o]

    def _release(self):
        self.data.eq_active[self.weld[self.held]] = 0
        self.held = None
        self.controller.payload_body, self.controller.payload_mass = -1, 0.0

    # ------------------------------------------------------------------ tea
    def _tea_tick(self):
        """Explicit tea stream: flow out of the spout when its tip is below the tea's
        free surface (Torricelli: v = sqrt(2 g dh), Q = Cd A v), carried by ballistic
        drops that either cross the cup's rim plane inside the opening (poured) or
        hit the rim, the saucer or the table (spilled)."""
        tp = self.teapot_params
        X_T = self.body_pose("teapot")
        self.tea_flow_ml_s = 0.0
        n_sub = 10
        emit_vol, tip, vel0 = 0.0, None, None
        if self.tea_pot_ml > 0:
            h_c = self.tea_pot_ml * 1e-6 / (np.pi * tp.radius**2)
            surf = X_T[:3, :3] @ np.array([0, 0, h_c]) + X_T[:3, 3]
            X_S = self.site_pose("teapot_spout")
            dh = surf[2] - X_S[2, 3]
            if dh > 0:
                v_exit = math.sqrt(2 * 9.81 * dh)
                q_ml = min(SPOUT_CD * SPOUT_AREA * v_exit * 1e6 * CONTROL_DT, self.tea_pot_ml)
                self.tea_pot_ml -= q_ml
                self.tea_poured_ml += q_ml
                self.tea_flow_ml_s = q_ml / CONTROL_DT
                # the stream leaves along the spout (the spout frame's x is the pour axis)
                outflow = X_T[:3, :3] @ ob.spout_direction(tp)
                emit_vol, tip, vel0 = q_ml / n_sub, X_S[:3, 3].copy(), outflow * v_exit
        if emit_vol == 0.0 and len(self._drops_vol) == 0:
            return
        X_C = self.site_pose("cup_center")
        c, z = X_C[:3, 3], X_C[:3, 2]
        p, v, vol = self._drops_p, self._drops_v, self._drops_vol
        dt = CONTROL_DT / n_sub
        for _ in range(n_sub):
            if emit_vol > 0.0:  # one drop leaves the spout every sub-step
                p = np.vstack([p, tip])
                v = np.vstack([v, vel0])
                vol = np.r_[vol, emit_vol]
            h_prev = (p - c) @ z
            p = p + v * dt
            v = v.copy()
            v[:, 2] -= 9.81 * dt
            h = (p - c) @ z
            cross = (h_prev >= 0) & (h < 0)
            gone = np.zeros(len(p), bool)
            if cross.any():
                radial = np.linalg.norm((p - c) - h[:, None] * z, axis=1)
                inside = cross & (radial < self.cup_inner - 0.002)
                self.tea_in_cup_ml += float(vol[inside].sum())
                rim = cross & ~inside & (radial < self.cup_params.radius + 0.002)
                self.tea_spilled_ml += float(vol[rim].sum())
                gone |= inside | rim
            landed = ~gone & (p[:, 2] < 0.0)
            self.tea_spilled_ml += float(vol[landed].sum())
            gone |= landed
            if gone.any():
                p, v, vol = p[~gone], v[~gone], vol[~gone]
        self._drops_p, self._drops_v, self._drops_vol = p, v, vol

    # ------------------------------------------------------------------ sugar
    def _sugar_update(self):
        d = self.data
        i = self.site["spoon_scoop"]
        ps = d.site_xpos[i]
        tilt = math.acos(min(1.0, max(-1.0, float(d.site_xmat[i][8]))))
        pb = d.site_xpos[self.site["bowl_center"]]
        radial_b = math.hypot(ps[0] - pb[0], ps[1] - pb[1])
        sugar_z = pb[2] - ob.BOWL_HEIGHT + ob.BOWL_SUGAR_Z
        if radial_b < ob.BOWL_RADIUS - 0.017 and ps[2] < sugar_z + 0.008:
            self._scoop_dipped = True
        if self._scoop_dipped and ps[2] > pb[2] + 0.005:
            self._scoop_dipped = False
            if tilt < np.radians(30) and not self.sugar_in_cup:
                self.sugar_loaded = True
        if self.sugar_loaded and tilt > np.radians(60):
            self.sugar_loaded = False
            self.sugar_spilled = True
        j = self.site["cup_center"]
        c = d.site_xpos[j]
        Rc = d.site_xmat[j].reshape(3, 3)
        z = Rc[:, 2]
        h = float((ps - c) @ z)
        if h > 0.02:  # well above the rim: nothing to update
            self._stir_last = None
            return
        radial_vec = (ps - c) - h * z
        radial = float(np.linalg.norm(radial_vec))
        in_cup = radial < self.cup_inner - 0.004 and -self.cup_params.height + 0.006 < h < -0.004
        if in_cup and self.sugar_loaded:
            self.sugar_loaded = False
            self.sugar_in_cup = True
        if in_cup and radial > 0.003:
            x_c = Rc[:, 0]
            y_c = Rc[:, 1]
            ang = math.atan2(float(radial_vec @ y_c), float(radial_vec @ x_c))
            if self._stir_last is not None:
                self.stir_angle += (ang - self._stir_last + np.pi) % (2 * np.pi) - np.pi
            self._stir_last = ang
        else:
            self._stir_last = None

    @property
    def tea_in_flight(self) -> bool:
        """Whether poured tea is still falling (drops between the spout and where they land)."""
        return bool(len(self._drops_vol))

    @property
    def stir_revolutions(self) -> int:
        return int(abs(self.stir_angle) // (2 * np.pi))

    # ------------------------------------------------------------------ base
    def move_base(self, x: float, y: float, yaw: float):
        """Drive the mobile base to the planar pose (x, y, yaw) at <= 0.2 m/s, 0.5 rad/s."""
        if not self.mobile_base:
            raise ValueError("move_base needs TeaWorld(mobile_base=True)")
        goal = np.array([x, y, yaw], dtype=np.float64)
        if not np.all(np.isfinite(goal)):
            raise ValueError(f"base goal must be finite, got {goal.tolist()}")
        self._base_goal, self._base_cmd = goal, None

    def set_base_velocity(self, vx: float, vy: float, wz: float):
        """Base-frame planar velocity (m/s, m/s, rad/s), held until changed; zeros stop."""
        if not self.mobile_base:
            raise ValueError("set_base_velocity needs TeaWorld(mobile_base=True)")
        cmd = np.array([vx, vy, wz], dtype=np.float64)
        if not np.all(np.isfinite(cmd)):
            raise ValueError(f"base velocity must be finite, got {cmd.tolist()}")
        self._base_goal = None
        self._base_cmd = None if not np.any(cmd) else cmd

    def _base_xyyaw(self):
        d = self.data
        if self.mobile_base:
            return d.qpos[self.base_q].copy()
        p = d.mocap_pos[self.base_mocap]
        qw, qz = d.mocap_quat[self.base_mocap][[0, 3]]
        return np.array([p[0], p[1], 2 * math.atan2(qz, qw)])

    def _move_base_step(self):
        """Drive the base's joints one physics step: its pose where the command takes it
        and its velocity the command's, so that contacts see the motion."""
        s = self._base_pose
        if self._base_cmd is None and self._base_goal is None:
            dp, dyaw = np.zeros(2), 0.0
        elif self._base_goal is not None:
            err = self._base_goal - s
            err[2] = (err[2] + np.pi) % (2 * np.pi) - np.pi
            dp = err[:2]
            n = np.linalg.norm(dp)
            dt = self.physics_dt
            dp = dp * min(1.0, 0.2 * dt / max(n, 1e-12))
            dyaw = float(np.clip(err[2], -0.5 * dt, 0.5 * dt))
            if n < 1e-5 and abs(err[2]) < 1e-5:
                self._base_goal = None
        else:
            c, sn = math.cos(s[2]), math.sin(s[2])
            vx, vy, wz = self._base_cmd
            dp = np.array([c * vx - sn * vy, sn * vx + c * vy]) * self.physics_dt
            dyaw = wz * self.physics_dt
        # the pose is set as well as the velocity mj_step integrates, so the arm's
        # reactions within a step never add up to a drift
        d, dt = self.data, self.physics_dt
        d.qpos[self.base_q] = s
        d.qvel[self.base_v] = [dp[0] / dt, dp[1] / dt, dyaw / dt]
        self._base_pose = s + [dp[0], dp[1], dyaw]  # where the step leaves it

    # ------------------------------------------------------------------ observe
    def site_pose(self, name: str) -> np.ndarray:
        i = self.site[name]
        return make_pose(self.data.site_xmat[i].reshape(3, 3), self.data.site_xpos[i])

    def body_pose(self, name: str) -> np.ndarray:
        i = self.body[name]
        return make_pose(self.data.xmat[i].reshape(3, 3), self.data.xpos[i])

    def tilt(self, name: str) -> float:
        """Angle between the object's z axis and world up (radians)."""
        return math.acos(float(np.clip(self.data.xmat[self.body[name]][8], -1.0, 1.0)))

    @property
    def gripper(self) -> float:
        qf = self.data.qpos[self.finger_q]
        return float(np.clip(1.0 - qf.sum() / (2 * panda.FINGER_TRAVEL), 0.0, 1.0))

    def observe(self, render: bool = False, task: str = "") -> Observation:
        X_WE = self.site_pose("tcp")
        aff = {n: self.site_pose(n) for n in (*ob.AFFORDANCE_SITES, "teapot_place")}
        tools = {"ee": X_WE.copy(), **{n: self.site_pose(n) for n in ob.TOOL_SITES}}
        images = {}
        if render:
            for cam in ("front", "wrist"):
                images.update(self.render(cam, depth=True))
        return Observation(t=self.tick * CONTROL_DT, X_WE=X_WE, gripper=self.gripper,
                           q=self.data.qpos[self.arm_q].copy(), X_WB=self.site_pose("base"),
                           affordances=aff, tools=tools, images=images, task=task,
                           scene={"tea_in_cup_ml": self.tea_in_cup_ml,
                                  "tea_spilled_ml": self.tea_spilled_ml,
                                  "tea_flowing": self.tea_in_flight,
                                  "tea_flow_ml_s": self.tea_flow_ml_s,
                                  "sugar_loaded": self.sugar_loaded,
                                  "sugar_in_cup": self.sugar_in_cup,
                                  "stir_revolutions": self.stir_revolutions,
                                  "held": self.held})

    def _update_visuals(self):
        m = self.model
        level = self.tea_in_cup_ml * 1e-6 / (np.pi * self.cup_inner**2) if self.tea_in_cup_ml else 0
        level = min(level, self.cup_params.height - 0.01)
        m.geom_size[self.cup_tea_geom][1] = max(level / 2, 0.0005)
        m.geom_pos[self.cup_tea_geom][2] = 0.006 + level / 2
        m.geom_rgba[self.cup_tea_geom][3] = 0.95 if level > 0 else 0.0
        m.geom_rgba[self.spoon_sugar_geom][3] = 1.0 if self.sugar_loaded else 0.0
        for i, mid in enumerate(self.drop_mocap):
            self.data.mocap_pos[mid] = self._drops_p[i] if i < len(self._drops_p) else (0, 0, -1)

    # ------------------------------------------------------------------ render
    def render(self, camera: str = "front", depth: bool = False) -> dict:
        """RGB (uint8 HxWx3) and optionally depth (float32 metres) from ``camera``."""
        if camera not in (*CAMERAS, "wrist"):
            raise ValueError(f"camera must be one of {(*CAMERAS, 'wrist')}, got {camera!r}")
        if self._renderer is None:
            h, w = self.image_size
            self._renderer = mujoco.Renderer(self.model, height=h, width=w)
        r = self._renderer
        r.update_scene(self.data, camera=camera)
        out = {camera: r.render().copy()}
        if depth:
            r.enable_depth_rendering()
            r.update_scene(self.data, camera=camera)
            out[f"{camera}_depth"] = r.render().copy()
            r.disable_depth_rendering()
        return out

    def camera_info(self) -> dict:
        """Per camera: intrinsics K (3x3, pixels) and world pose X_WC (OpenCV
        convention: x right, y down, z forward) for the current state."""
        h, w = self.image_size
        out = {}
        for cam in (*CAMERAS, "wrist"):
            cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
            fovy = np.radians(self.model.cam_fovy[cid])
            f = 0.5 * h / math.tan(fovy / 2)
            K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
            R_WC_gl = self.data.cam_xmat[cid].reshape(3, 3)
            R_WC = R_WC_gl @ np.diag([1.0, -1.0, -1.0])  # GL (-z forward) -> OpenCV
            out[cam] = {"K": K, "X_WC": make_pose(R_WC, self.data.cam_xpos[cid]),
                        "width": w, "height": h}
        return out

    def marker_layout(self) -> dict:
        """ArUco markers (cv2.aruco DICT_4X4_50), plus ``cameras`` (see camera_info).

        Per object: ``markers``, a list of ``{"id", "side_m", "X_OM"}`` (the black
        square's side in metres, the marker's pose in the object body frame O; the cup
        and the teapot carry several, around their walls), and ``X_OA``, the pose of
        each of the object's affordance frames in O (a marker's marker-to-affordance
        transform is ``inv(X_OM) @ X_OA``). Marker frame = OpenCV's: origin at the
        square's centre, x toward the marker's right edge, y toward its top edge, z
        out of the surface (corners TL, TR, BR, BL at (-s/2, s/2), (s/2, s/2),
        (s/2, -s/2), (-s/2, -s/2)). The teaspoon has no marker (too small); track it
        through the sim truth or the perception models."""
        if not self.markers:
            raise ValueError("this world was built with markers=False")
        m, d = self.model, self.data
        out = {"dictionary": MARKER_DICT, "objects": {}, "cameras": self.camera_info()}
        aff_of = {"cup": ("cup_handle", "cup_center", "cup_base"), "saucer": ("saucer_center",),
                  "teapot": ("teapot_handle", "teapot_base", "teapot_spout"),
                  "bowl": ("bowl_center",)}
        for o, placements in MARKERS.items():
            X_OW = np.linalg.inv(self.body_pose(o))
            markers = []
            for mid, _ in placements:
                gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, marker_geom_name(o, mid))
                X_WG = make_pose(d.geom_xmat[gid].reshape(3, 3), d.geom_xpos[gid])
                # the texture's top-left corner sits at the plate's (-x, +y) corner of its
                # +z face, so OpenCV's marker frame is the plate frame moved onto that face
                X_WM = X_WG @ make_pose(np.eye(3), [0, 0, m.geom_size[gid][2]])
                markers.append({"id": mid, "side_m": float(2 * m.geom_size[gid][0] * BLACK_FRACTION),
                                "X_OM": X_OW @ X_WM})
            out["objects"][o] = {"markers": markers,
                                 "X_OA": {a: X_OW @ self.site_pose(a) for a in aff_of[o]}}
        return out
