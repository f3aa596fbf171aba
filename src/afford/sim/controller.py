"""Operational-space (Cartesian impedance with inertia shaping) control of the arm.

Runs at the physics rate: every physics step gets a torque from the TCP pose error
to an interpolated target, the task-space inertia, gravity/Coriolis compensation
(``qfrc_bias``), a payload feed-forward for a grasped object and a null-space pull
toward a rest posture that keeps the redundant joint away from its limits.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from afford import panda
from afford.frames.so3 import rotation_error


class OSCController:
    def __init__(self, model: mujoco.MjModel, tcp_site: str = "tcp", kp_pos: float = 600.0,
                 kp_rot: float = 500.0, kp_null: float = 10.0):
        self.model = model
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tcp_site)
        if self.site < 0:
            raise ValueError(f"robot model has no site named {tcp_site!r}")
        self.hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand")
        # the arm's dofs and joints; a driven base's dofs come before them
        j1 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint1")
        a, q = int(model.jnt_dofadr[j1]), int(model.jnt_qposadr[j1])
        self.arm, self.arm_q = slice(a, a + 7), slice(q, q + 7)
        self.carrier = slice(0, a) if a else None
        self.kp = np.r_[np.full(3, kp_pos), np.full(3, kp_rot)]
        self.kd = 2.0 * np.sqrt(self.kp)
        self.kp_null = kp_null
        self.kd_null = 2.0 * np.sqrt(kp_null)
        self.q_rest = panda.Q_HOME.copy()
        self._jac = np.zeros((6, model.nv))
        self._Mfull = np.zeros((model.nv, model.nv))
        self._M = np.zeros((7, 7))
        self._JMinv = np.zeros((6, 7))
        self._jr_load = np.zeros((3, model.nv))
        self._jp_load = np.zeros((3, model.nv))
        self._reg = 1e-4 * np.eye(6)
        self._e = np.zeros(6)
        self._vt = np.zeros(6)
        self._LF = np.zeros(6)
        self._Lt = np.zeros(6)
        self.payload_mass = 0.0
        self.payload_body = -1

    def torque(self, data: mujoco.MjData, p_target, R_target, v_target, w_target) -> np.ndarray:
        m = self.model
        jac = self._jac
        mujoco.mj_jacSite(m, data, jac[:3], jac[3:], self.site)
        arm = self.arm
        J = jac[:, arm]
        # arm inertia; a grasped object (welded to the hand) adds its spatial inertia
        # seen through its COM Jacobian, like setting the load on a real Franka
        mujoco.mj_fullM(m, data, self._Mfull)
        M = self._M
        M[:] = self._Mfull[arm, arm]
        if self.payload_body >= 0 and self.payload_mass > 0:
            b = self.payload_body
            mujoco.mj_jac(m, data, self._jp_load, self._jr_load, data.xipos[b], self.hand)
            Jp, Jr = self._jp_load[:, arm], self._jr_load[:, arm]
            Rb = data.ximat[b].reshape(3, 3)
            I_W = Rb @ (m.body_inertia[b][:, None] * Rb.T)
            M += self.payload_mass * (Jp.T @ Jp) + Jr.T @ I_W @ Jr
        mujoco.mju_cholFactor(M, 0.0)
        JMinv = self._JMinv  # rows: M^-1 J^T columns
        for i in range(6):
            mujoco.mju_cholSolve(JMinv[i], M, jac[i, arm].copy())
        MinvJt = JMinv.T
        # task-space inertia Lam = (J M^-1 J^T)^-1, applied through a Cholesky solve
        A = J @ MinvJt + self._reg
        mujoco.mju_cholFactor(A, 0.0)
        qd = data.qvel[arm]
        p = data.site_xpos[self.site]
        R = data.site_xmat[self.site].reshape(3, 3)
        e = self._e
        e[:3] = p_target - p
        e[3:] = rotation_error(R_target, R)
        # cap the error so a far target gives a bounded pull, not a jump
        n = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
        if n > 0.05:
            e[:3] *= 0.05 / n
        n = math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)
        if n > 0.5:
            e[3:] *= 0.5 / n
        self._vt[:3] = v_target
        self._vt[3:] = w_target
        v = J @ qd  # the TCP's velocity relative to the base
        if self.carrier is not None:
            # the target and its velocity are the world's: damp the TCP's world velocity,
            # which on a driven base adds the base's motion at the TCP (a damping of the
            # joints' velocity alone held a world-fixed target 4.7 mm behind a base driving
            # at 0.04 m/s and turning at 0.08 rad/s)
            v += jac[:, self.carrier] @ data.qvel[self.carrier]
        F = self.kp * e + self.kd * (self._vt - v)
        LF = self._LF
        mujoco.mju_cholSolve(LF, A, F)
        tau = J.T @ LF + data.qfrc_bias[arm]
        # null space: joint-space pull to a rest posture, projected (dynamically
        # consistent) so it does not disturb the TCP
        tau0 = self.kp_null * (self.q_rest - data.qpos[self.arm_q]) - self.kd_null * qd
        # (I - J^T Jbar^T) tau0 with Jbar = M^-1 J^T Lam
        mujoco.mju_cholSolve(self._Lt, A, MinvJt.T @ tau0)
        tau += tau0 - J.T @ self._Lt
        if self.payload_body >= 0 and self.payload_mass > 0:
            tau += self._jp_load[2, arm] * (9.81 * self.payload_mass)
        return np.clip(tau, -panda.TAU_MAX, panda.TAU_MAX)
