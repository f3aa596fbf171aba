"""Model-based object pose tracking from depth: the ``PoseTracker`` protocol and a
built-in point-to-plane ICP tracker.

The tracker keeps the object pose ``X_WO``. Each frame it re-renders the part of
the object model the camera can see at the current estimate (a point z-buffer
plus back-face culling), back-projects the depth pixels of the object (mask, or a
region around the predicted silhouette), and aligns the two with point-to-plane
ICP (scipy cKDTree correspondences, linearised least squares; or open3d's
``registration_icp`` with ``backend="open3d"`` when open3d is installed).

Without a mask, the object's depth points are those within ``roi_margin_m`` (1 cm) of
the visible model surface at the last pose, so the object may move at most about that
much between frames (a larger margin lets table points in and biases the fit); with a
mask (e.g. from SAM) any motion within ICP's convergence basin (~2 cm, ~10 deg) is fine.

Tracking loss is reported when the fitness (fraction of observed points with a
model point within ``inlier_m``) drops below ``min_fitness``, the inlier RMSE is
above ``max_rmse_m``, or too few depth points belong to the object.

FoundationPose (Wen et al. 2024, what the paper uses) fits the same protocol; see
:class:`FoundationPoseAdapter`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from afford.frames import check_pose, invert_pose, make_pose, transform_points
from afford.perception.camera import PinholeCamera


@dataclass(frozen=True)
class RGBDFrame:
    """One camera frame: colour (H, W, 3) uint8, depth (H, W) metres or None, time."""

    color: np.ndarray
    depth: np.ndarray | None
    t: float
    camera: PinholeCamera


@dataclass(frozen=True)
class PoseEstimate:
    X_WO: np.ndarray
    t: float
    fitness: float
    rmse_m: float
    lost: bool
    reason: str = ""
    n_points: int = 0
    # Render-and-compare: of the visible model points with a depth reading that is not
    # in front of them (occluders are ignored), the fraction whose depth agrees.
    consistency: float = float("nan")


@runtime_checkable
class PoseTracker(Protocol):
    """Model-based 6-DoF object tracker (ICP below; FoundationPose via its adapter)."""

    def initialize(self, frame: RGBDFrame, mask: np.ndarray | None, X_WO_init) -> PoseEstimate:
        ...

    def track(self, frame: RGBDFrame, mask: np.ndarray | None = None) -> PoseEstimate:
        ...


# ------------------------------------------------------------------ object model
@dataclass(frozen=True)
class ObjectModel:
    """Surface samples of an object mesh in its own frame O, with outward normals."""

    points_O: np.ndarray
    normals_O: np.ndarray

    @classmethod
    def from_mesh(cls, vertices, faces, n_points: int = 4000, seed: int = 0) -> ObjectModel:
        """Area-weighted samples of a triangle mesh (normals from the face winding)."""
        V = np.asarray(vertices, dtype=np.float64)
        F = np.asarray(faces, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
            raise ValueError(f"mesh needs vertices (N, 3) and faces (M, 3), got {V.shape}, {F.shape}")
        if F.min() < 0 or F.max() >= len(V):
            raise ValueError(f"mesh faces index vertices 0..{len(V) - 1}, got {F.min()}..{F.max()}")
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        cross = np.cross(b - a, c - a)
        area = 0.5 * np.linalg.norm(cross, axis=1)
        if area.sum() <= 0:
            raise ValueError("mesh has zero surface area")
        rng = np.random.default_rng(seed)
        idx = rng.choice(len(F), size=int(n_points), p=area / area.sum())
        r1, r2 = rng.random(n_points), rng.random(n_points)
        s = np.sqrt(r1)
        pts = (1 - s)[:, None] * a[idx] + (s * (1 - r2))[:, None] * b[idx] + (s * r2)[:, None] * c[idx]
        nrm = cross[idx] / np.maximum(np.linalg.norm(cross[idx], axis=1, keepdims=True), 1e-12)
        return cls(pts, nrm)

    @classmethod
    def from_boxes(cls, boxes, n_points: int = 4000, seed: int = 0) -> ObjectModel:
        """Union of boxes ``(X_OB, half_sizes)``: e.g. the collision boxes of a sim object."""
        verts, faces = [], []
        for X_OB, half in boxes:
            v, f = box_mesh(half)
            faces.append(f + sum(len(x) for x in verts))
            verts.append(transform_points(np.asarray(X_OB, dtype=np.float64), v))
        return cls.from_mesh(np.concatenate(verts), np.concatenate(faces), n_points, seed)


    @classmethod
    def from_mujoco_body(cls, model, body: str | int, groups=(0, 1), n_points: int = 4000,
                         seed: int = 0) -> ObjectModel:
        """Surface samples of the geoms of one MuJoCo body, in the body frame.

        Boxes, spheres, cylinders, capsules and meshes are supported; only geoms in
        ``groups`` are used (e.g. leave out marker plates or visual-only liquid).
        """
        import mujoco

        bid = body if isinstance(body, int) else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                                   body)
        if bid < 0 or bid >= model.nbody:
            raise ValueError(f"body {body!r} is not in the MuJoCo model")
        G = mujoco.mjtGeom
        verts, faces = [], []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != bid or model.geom_group[g] not in groups:
                continue
            t, size = model.geom_type[g], model.geom_size[g]
            if t == G.mjGEOM_BOX:
                v, f = box_mesh(size)
            elif t == G.mjGEOM_SPHERE:
                v, f = _capsule_mesh(size[0], 0.0)
            elif t == G.mjGEOM_CAPSULE:
                v, f = _capsule_mesh(size[0], size[1])
            elif t == G.mjGEOM_CYLINDER:
                v, f = _cylinder_mesh(size[0], size[1])
            elif t == G.mjGEOM_MESH:
                mid = model.geom_dataid[g]
                va, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
                fa, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
                v = np.asarray(model.mesh_vert[va:va + nv], dtype=np.float64)
                f = np.asarray(model.mesh_face[fa:fa + nf], dtype=np.int64)
            else:
                continue  # planes, height fields: not object surfaces
            q = model.geom_quat[g]
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, q)
            faces.append(f + sum(len(x) for x in verts))
            verts.append(v @ R.reshape(3, 3).T + model.geom_pos[g])
        if not verts:
            raise ValueError(f"body {body!r} has no box/sphere/capsule/cylinder/mesh geoms "
                             f"in groups {tuple(groups)}")
        return cls.from_mesh(np.concatenate(verts), np.concatenate(faces), n_points, seed)


def _cylinder_mesh(radius: float, half_height: float, n: int = 32):
    """Closed cylinder along z, outward winding."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], 1)
    V = np.concatenate([np.c_[ring, np.full(n, -half_height)], np.c_[ring, np.full(n, half_height)],
                        [[0, 0, -half_height], [0, 0, half_height]]])
    F = []
    for i in range(n):
        j = (i + 1) % n
        F += [(i, j, n + j), (i, n + j, n + i), (2 * n, j, i), (2 * n + 1, n + i, n + j)]
    return V, np.array(F)


def _capsule_mesh(radius: float, half_height: float, n: int = 24, m: int = 8):
    """Capsule along z (a sphere when half_height is 0): UV rings, outward winding."""
    rings = []
    for k in range(1, m + 1):  # lower hemisphere up to the equator, pole excluded
        phi = -np.pi / 2 + np.pi / 2 * k / m
        rings.append((radius * np.cos(phi), -half_height + radius * np.sin(phi)))
    for k in range(0, m):  # upper hemisphere from the equator, pole excluded
        phi = np.pi / 2 * k / m
        rings.append((radius * np.cos(phi), half_height + radius * np.sin(phi)))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = [np.c_[r * np.cos(a), r * np.sin(a), np.full(n, z)] for r, z in rings]
    V = np.concatenate(V + [[[0, 0, -half_height - radius], [0, 0, half_height + radius]]])
    L = len(rings)
    bottom, top = L * n, L * n + 1
    F = []
    for r in range(L - 1):
        for i in range(n):
            j = (i + 1) % n
            F += [(r * n + i, r * n + j, (r + 1) * n + j), (r * n + i, (r + 1) * n + j, (r + 1) * n + i)]
    for i in range(n):
        j = (i + 1) % n
        F += [(bottom, j, i), (top, (L - 1) * n + i, (L - 1) * n + j)]
    return V, np.array(F)


def box_mesh(half_sizes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward-wound triangles of an axis-aligned box centred at 0."""
    h = np.asarray(half_sizes, dtype=np.float64)
    if h.shape != (3,) or np.any(h <= 0):
        raise ValueError(f"box half_sizes must be 3 positive numbers, got {half_sizes!r}")
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F = []
    for a, b, c, d in quads:
        F += [(a, b, c), (a, c, d)]
    F = np.array(F)
    # Make every triangle wind outward (normal pointing away from the centre).
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", n, tri.mean(1)) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F


def visible_indices(model: ObjectModel, X_WO, camera: PinholeCamera, cell_px: int = 3,
                    tol_m: float = 0.004) -> np.ndarray:
    """Indices of the model points the camera sees at pose ``X_WO``: back-face culling
    plus a coarse point z-buffer (``cell_px`` pixels per cell) -- a cheap re-rendering
    of the visible surface."""
    p_W = transform_points(X_WO, model.points_O)
    n_W = model.normals_O @ X_WO[:3, :3].T
    facing = np.einsum("ij,ij->i", n_W, camera.X_WC[:3, 3] - p_W) > 0
    p_C = transform_points(camera.X_CW, p_W)
    keep = facing & (p_C[:, 2] > 1e-3)
    idx = np.nonzero(keep)[0]
    if len(idx) == 0:
        return idx
    uv = camera.project_camera(p_C[idx])
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    idx, uv = idx[inside], uv[inside]
    if len(idx) == 0:
        return idx
    cells = (uv // cell_px).astype(np.int64)
    key = cells[:, 1] * (camera.width // cell_px + 1) + cells[:, 0]
    zbuf = np.full(key.max() + 1, np.inf)
    np.minimum.at(zbuf, key, p_C[idx, 2])
    return idx[p_C[idx, 2] <= zbuf[key] + tol_m]


def visible_points(model: ObjectModel, X_WO, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """World points and normals of the visible model surface at ``X_WO``."""
    idx = visible_indices(model, X_WO, camera)
    return transform_points(X_WO, model.points_O[idx]), model.normals_O[idx] @ X_WO[:3, :3].T


def depth_consistency(model: ObjectModel, X_WO, camera: PinholeCamera, depth,
                      tol_m: float = 0.005) -> tuple[float, int]:
    """Compare the re-rendered visible model surface with the depth image.

    Returns (consistent / (consistent + seen-through), number of such points). A model
    point is *seen through* when the measured depth lies behind it (free space where
    the object should be); points with something in front of them are occluded and
    not counted, so a hand covering part of the object does not count as an error.
    """
    idx = visible_indices(model, X_WO, camera)
    if len(idx) == 0:
        return 0.0, 0
    p_C = transform_points(camera.X_CW @ X_WO, model.points_O[idx])
    uv = np.round(camera.project_camera(p_C)).astype(np.int64)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    z_obs = np.asarray(depth, dtype=np.float64)[uv[ok, 1], uv[ok, 0]]
    z_mod = p_C[ok, 2]
    valid = np.isfinite(z_obs) & (z_obs > 0)
    agree = valid & (np.abs(z_obs - z_mod) <= tol_m)
    through = valid & (z_obs > z_mod + tol_m)
    n = int(agree.sum() + through.sum())
    return (float(agree.sum()) / n if n else 0.0), n


def _point_to_plane_step(src, dst, nrm) -> np.ndarray:
    """Small rigid motion T (4x4) minimising sum((n . (T src - dst))^2), linearised."""
    A = np.concatenate([np.cross(src, nrm), nrm], axis=1)
    b = -np.einsum("ij,ij->i", nrm, src - dst)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    return make_pose(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])


class ICPPoseTracker:
    """Depth + object-model point-to-plane ICP tracker (implements ``PoseTracker``)."""

    def __init__(self, model: ObjectModel, max_correspondence_m: float = 0.03,
                 inlier_m: float = 0.005, iterations: int = 30, min_fitness: float = 0.6,
                 max_rmse_m: float = 0.006, min_points: int = 50, stride: int = 2,
                 roi_margin_m: float = 0.01, backend: str = "scipy", revisit: int = 1):
        if backend not in ("scipy", "open3d"):
            raise ValueError(f"backend must be 'scipy' or 'open3d', got {backend!r}")
        if backend == "open3d":
            try:
                import open3d  # noqa: F401
            except ImportError as exc:
                raise ImportError(
                    "backend='open3d' needs open3d: pip install 'afford[icp]' (open3d also needs "
                    "libusb-1.0 on Linux); backend='scipy' works without it"
                ) from exc
        for key, v in dict(max_correspondence_m=max_correspondence_m, inlier_m=inlier_m,
                           max_rmse_m=max_rmse_m, roi_margin_m=roi_margin_m).items():
            if not v > 0:
                raise ValueError(f"{key} must be > 0, got {v!r}")
        if not 0 <= min_fitness <= 1:
            raise ValueError(f"min_fitness must be in [0, 1], got {min_fitness!r}")
        self.model = model
        self.max_corr = float(max_correspondence_m)
        self.inlier_m = float(inlier_m)
        self.iterations = int(iterations)
        self.min_fitness = float(min_fitness)
        self.max_rmse_m = float(max_rmse_m)
        self.min_points = int(min_points)
        self.stride = int(stride)
        self.roi_margin_m = float(roi_margin_m)
        self.backend = backend
        self.revisit = max(1, int(revisit))  # iterations between visibility re-renders
        self.X_WO: np.ndarray | None = None
        self._X_prev: np.ndarray | None = None
        self.last: PoseEstimate | None = None

    # -------------------------------------------------------------- protocol
    def initialize(self, frame: RGBDFrame, mask=None, X_WO_init=None) -> PoseEstimate:
        if X_WO_init is None:
            raise ValueError("X_WO_init is needed (e.g. from detection + a coarse estimate)")
        self.X_WO = check_pose(X_WO_init, "X_WO_init").copy()
        self._X_prev = None
        return self.track(frame, mask)

    def track(self, frame: RGBDFrame, mask=None) -> PoseEstimate:
        if self.X_WO is None:
            raise ValueError("track() before initialize(): no pose to start from")
        if frame.depth is None:
            raise ValueError("ICP tracking needs a depth image (frame.depth is None)")
        cam = frame.camera
        obs, _ = cam.depth_to_points(frame.depth, mask=mask, stride=self.stride)
        if mask is None:
            obs = self._near_model(obs, cam)
        if len(obs) < self.min_points:
            est = PoseEstimate(self.X_WO.copy(), frame.t, 0.0, float("inf"), True,
                               f"only {len(obs)} depth points on the object < min_points "
                               f"{self.min_points}", len(obs))
            self.last = est
            return est
        starts = [self.X_WO]
        if self._X_prev is not None:  # constant-velocity prediction
            starts.append(self.X_WO @ invert_pose(self._X_prev) @ self.X_WO)
        if mask is not None:
            # The object moved beyond ICP's basin (e.g. lifted quickly): re-seed the
            # translation so the predicted visible surface sits on the masked points.
            for X0 in list(starts):
                vis, _ = visible_points(self.model, X0, cam)
                if len(vis):
                    X1 = X0.copy()
                    X1[:3, 3] += obs.mean(0) - vis.mean(0)
                    starts.append(X1)
        for X0 in starts:  # the first start that tracks wins; later ones only when lost
            X_WO = self._align(obs, cam, X0) if self.backend == "scipy" \
                else self._align_open3d(obs, cam, X0)
            fitness, rmse = self._score(obs, X_WO, cam)
            consistency, n_cons = depth_consistency(self.model, X_WO, cam, frame.depth,
                                                    self.inlier_m)
            lost, reason = False, ""
            if fitness < self.min_fitness:
                lost, reason = True, f"ICP fitness {fitness:.2f} < min_fitness {self.min_fitness}"
            elif n_cons < self.min_points or consistency < self.min_fitness:
                lost, reason = True, (f"render/depth consistency {consistency:.2f} over {n_cons} "
                                      f"points < min_fitness {self.min_fitness} (occluded or wrong)")
            elif rmse > self.max_rmse_m:
                lost, reason = True, (f"ICP rmse {1e3 * rmse:.1f} mm > max_rmse_m "
                                      f"{1e3 * self.max_rmse_m:.1f} mm")
            if not lost:
                break
        if not lost:
            self._X_prev, self.X_WO = self.X_WO, X_WO
        est = PoseEstimate(X_WO, frame.t, fitness, rmse, lost, reason, len(obs), consistency)
        self.last = est
        return est

    # ------------------------------------------------------------- internals
    def _near_model(self, obs, cam):
        vis, _ = visible_points(self.model, self.X_WO, cam)
        if len(vis) == 0 or len(obs) == 0:
            return obs[:0]
        d, _ = cKDTree(vis).query(obs, distance_upper_bound=self.roi_margin_m)
        return obs[np.isfinite(d)]

    def _align(self, obs, cam, X_start) -> np.ndarray:
        X_WO = np.array(X_start, dtype=np.float64)
        thresh = self.max_corr
        for k in range(self.iterations):
            if k % self.revisit == 0:  # re-render the visible surface as the pose moves
                vis_O_idx = self._visible_index(X_WO, cam)
                pts_O, nrm_O = self.model.points_O[vis_O_idx], self.model.normals_O[vis_O_idx]
            p_W = transform_points(X_WO, pts_O)
            n_W = nrm_O @ X_WO[:3, :3].T
            d, j = cKDTree(p_W).query(obs, distance_upper_bound=thresh)
            ok = np.isfinite(d)
            if ok.sum() < 6:
                break
            T = _point_to_plane_step(obs[ok], p_W[j[ok]], n_W[j[ok]])
            X_WO = invert_pose(T) @ X_WO  # moving the data by T = moving the model by T^-1
            step = np.linalg.norm(T[:3, 3]) + 0.05 * np.linalg.norm(Rotation.from_matrix(T[:3, :3]).as_rotvec())
            rmse = float(np.sqrt(np.mean(d[ok] ** 2)))
            thresh = max(self.inlier_m, min(thresh, 3 * rmse))
            if step < 1e-6:
                break
        u, _, vt = np.linalg.svd(X_WO[:3, :3])
        X_WO[:3, :3] = u @ vt
        return X_WO

    def _visible_index(self, X_WO, cam) -> np.ndarray:
        return visible_indices(self.model, X_WO, cam)

    def _align_open3d(self, obs, cam, X_start) -> np.ndarray:
        import open3d as o3d

        X_start = np.array(X_start, dtype=np.float64)
        idx = self._visible_index(X_start, cam)
        tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
            transform_points(X_start, self.model.points_O[idx])))
        tgt.normals = o3d.utility.Vector3dVector(self.model.normals_O[idx] @ X_start[:3, :3].T)
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(obs))
        res = o3d.pipelines.registration.registration_icp(
            src, tgt, self.max_corr, np.eye(4),
            o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=self.iterations),
        )
        return invert_pose(np.asarray(res.transformation)) @ X_start

    def _score(self, obs, X_WO, cam) -> tuple[float, float]:
        vis, _ = visible_points(self.model, X_WO, cam)
        if len(vis) == 0:
            return 0.0, float("inf")
        d, _ = cKDTree(vis).query(obs)
        inl = d < self.inlier_m
        fitness = float(inl.mean())
        rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
        return fitness, rmse


class FoundationPoseAdapter:
    """``PoseTracker`` over a FoundationPose estimator (github.com/NVlabs/FoundationPose).

    FoundationPose is not on PyPI and needs CUDA; build it from its repository and pass
    the estimator object (``FoundationPose(model_pts, model_normals, mesh=...)``). Its
    ``register(K, rgb, depth, ob_mask, iteration)`` and ``track_one(rgb, depth, K,
    iteration)`` return the object pose in the camera frame (4x4, OpenCV convention);
    this adapter turns it into ``X_WO`` with the camera extrinsics. It reports no
    fitness of its own, so loss detection re-renders the model at the returned pose and
    compares it with the depth image (:func:`depth_consistency`). Not exercised in tests against the real
    FoundationPose (no GPU/weights here); tests use an estimator double.
    """

    def __init__(self, estimator, model: ObjectModel, register_iterations: int = 5,
                 track_iterations: int = 2, min_fitness: float = 0.5, inlier_m: float = 0.005):
        for name in ("register", "track_one"):
            if not callable(getattr(estimator, name, None)):
                raise ValueError(f"estimator must have a callable {name}() (FoundationPose API)")
        self.estimator = estimator
        self.model = model
        self.min_fitness = float(min_fitness)
        self.inlier_m = float(inlier_m)
        self.min_points = 50
        self.register_iterations = register_iterations
        self.track_iterations = track_iterations
        self.X_WO: np.ndarray | None = None

    def _finish(self, frame: RGBDFrame, X_CO) -> PoseEstimate:
        X_WO = frame.camera.X_WC @ check_pose(np.asarray(X_CO, dtype=np.float64), "X_CO")
        self.X_WO = X_WO
        if frame.depth is None:
            return PoseEstimate(X_WO, frame.t, float("nan"), float("nan"), False, "no depth to score")
        cons, n = depth_consistency(self.model, X_WO, frame.camera, frame.depth, self.inlier_m)
        lost = n < self.min_points or cons < self.min_fitness
        reason = (f"render/depth consistency {cons:.2f} over {n} points < min_fitness "
                  f"{self.min_fitness}") if lost else ""
        return PoseEstimate(X_WO, frame.t, cons, float("nan"), lost, reason, n, cons)

    def initialize(self, frame: RGBDFrame, mask, X_WO_init=None) -> PoseEstimate:
        if mask is None:
            raise ValueError("FoundationPose registration needs an object mask (e.g. from SAM)")
        X_CO = self.estimator.register(K=frame.camera.K, rgb=frame.color, depth=frame.depth,
                                       ob_mask=np.asarray(mask, bool),
                                       iteration=self.register_iterations)
        return self._finish(frame, X_CO)

    def track(self, frame: RGBDFrame, mask=None) -> PoseEstimate:
        if self.X_WO is None:
            raise ValueError("track() before initialize()")
        X_CO = self.estimator.track_one(rgb=frame.color, depth=frame.depth, K=frame.camera.K,
                                        iteration=self.track_iterations)
        return self._finish(frame, X_CO)
