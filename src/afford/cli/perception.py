"""``afford perception inspect|calibrate``: look at what the marker tracker sees, and
measure marker-to-affordance transforms.

    afford perception inspect IMAGE_OR_RECORDING --layout layout.toml [--camera cam.json]
        [--frame N] [--out overlay.png]
    afford perception calibrate --observations obs.json --marker-id 3 --marker-length 0.04
        [--object cup --affordance cup_handle] [--out cup.toml]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from afford.cli.args import output_file


def register(subparsers) -> None:
    p = subparsers.add_parser("perception", help="inspect marker tracking, calibrate markers")
    sub = p.add_subparsers(dest="perception_command", metavar="ACTION", required=True)

    i = sub.add_parser("inspect", help="draw detected markers and affordance frames (PNG)",
                       description="Detect ArUco markers in an image (or one frame of a "
                       "recording folder) and draw the markers and the affordance frames of "
                       "the layout over it.")
    i.add_argument("source", help="image file (PNG/JPG) or recording folder (camera.json, color/)")
    i.add_argument("--layout", help="marker layout TOML (without it: markers only)")
    i.add_argument("--camera", help="camera JSON (PinholeCamera.save); recordings carry their own")
    i.add_argument("--frame", type=int, default=0, help="frame of a recording (default 0)")
    i.add_argument("--out", default=None, help="output PNG (default: SOURCE_inspect.png)")
    i.add_argument("--detect", metavar="TEXT", default=None,
                   help="also draw open-vocabulary detections of TEXT (Grounding DINO)")
    i.add_argument("--detector-model", default=None,
                   help="from_pretrained name or folder (default IDEA-Research/grounding-dino-tiny)")
    i.add_argument("--box-threshold", type=float, default=0.35)
    i.set_defaults(func=_inspect)

    c = sub.add_parser("calibrate", help="marker-to-affordance transform from observations",
                       description="Each observation is an image with the marker in view, "
                       "its camera, and the affordance pose X_WA measured independently "
                       "(e.g. the robot tool placed on it). Prints/writes a layout TOML.")
    c.add_argument("--observations", required=True,
                   help='JSON list of {"image": PATH, "camera": CAMERA_JSON, "X_WA": 4x4}')
    c.add_argument("--marker-id", type=int, required=True)
    c.add_argument("--marker-length", type=float, required=True, help="black square side (m)")
    c.add_argument("--dictionary", default="DICT_4X4_50")
    c.add_argument("--object", default="object")
    c.add_argument("--affordance", default="affordance")
    c.add_argument("--upright", action="store_true",
                   help="resolve the IPPE ambiguity assuming the marker faces up")
    c.add_argument("--out", default=None, help="write the layout TOML here")
    c.set_defaults(func=_calibrate)


def _fail(cmd: str, msg: str) -> int:
    print(f"afford perception {cmd}: {msg}", file=sys.stderr)
    return 2


def _load_image(path: Path):
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot read image {str(path)!r}")
    return bgr[..., ::-1].copy()


def _inspect(args) -> int:
    import cv2
    import numpy as np

    from afford.perception import AffordanceTracker, ArucoMarkerDetector, MarkerLayout
    from afford.perception.calibration import draw_frame
    from afford.perception.camera import PinholeCamera
    from afford.perception.sources import RecordingPlayer

    src = Path(args.source)
    try:
        camera = PinholeCamera.load(args.camera) if args.camera else None
        if src.is_dir():
            rec = RecordingPlayer(src)
            frame = rec[args.frame]
            image, camera, t = frame.color, camera or rec.camera, frame.t
        elif src.is_file():
            image, t = _load_image(src), 0.0
        else:
            return _fail("inspect", f"source {str(src)!r} does not exist")
        layout = MarkerLayout.load(args.layout) if args.layout else None
    except (ValueError, IndexError) as exc:
        return _fail("inspect", str(exc))
    dictionary = layout.settings.dictionary if layout else "DICT_4X4_50"
    dets = ArucoMarkerDetector(dictionary).detect(image)
    bgr = np.ascontiguousarray(image[..., ::-1])
    if dets:
        cv2.aruco.drawDetectedMarkers(
            bgr, [d.corners.reshape(1, 4, 2).astype(np.float32) for d in dets],
            np.array([[d.marker_id] for d in dets], dtype=np.int32))
    out = np.ascontiguousarray(bgr[..., ::-1])
    lines = [f"{len(dets)} marker(s): {sorted(d.marker_id for d in dets)}"]
    if layout is not None:
        if camera is None:
            return _fail("inspect", "--camera is needed to draw affordance frames of an image")
        if image.shape[:2] != (camera.height, camera.width):
            return _fail("inspect", f"image is {image.shape[1]}x{image.shape[0]} but the camera "
                                    f"is {camera.width}x{camera.height}")
        tracker = AffordanceTracker(layout, {camera.name: camera})
        poses = tracker.update({camera.name: image}, t)
        for ob in tracker.last_observations:
            lines.append(f"marker {ob.marker_id} ({ob.object_name}) in {ob.camera}: "
                         f"reprojection {ob.reprojection_px:.2f} px, quality {ob.quality:.2f}"
                         + ("" if ob.accepted else f", REJECTED: {ob.reason}"))
        for name, tp in poses.items():
            if tp.X_WA is not None:
                out = draw_frame(out, camera, tp.X_WA, f"{name} q={tp.quality:.2f}")
                p = tp.X_WA[:3, 3]
                lines.append(f"{name}: {tp.status} p_WA=({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m "
                             f"quality {tp.quality:.2f}")
            else:
                lines.append(f"{name}: {tp.status} ({tp.reason})")
    if args.detect:
        from afford.perception.markerfree import DEFAULT_DETECTOR, GroundingDinoDetector

        try:
            detector = GroundingDinoDetector.from_pretrained(
                args.detector_model or DEFAULT_DETECTOR, box_threshold=args.box_threshold,
                text_threshold=min(args.box_threshold, 0.25))
        except OSError as exc:
            return _fail("inspect", f"cannot load detector {args.detector_model!r}: {exc}")
        found = detector.detect(image, args.detect)
        for d in found[:10]:
            x0, y0, x1, y1 = (int(round(v)) for v in d.box_xyxy)
            cv2.rectangle(out, (x0, y0), (x1, y1), (255, 0, 255), 1)
            cv2.putText(out, f"{args.detect} {d.score:.2f}", (x0, max(y0 - 3, 8)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 0, 255), 1, cv2.LINE_AA)
        lines.append(f"{len(found)} detection(s) of {args.detect!r}"
                     + (f", best score {found[0].score:.2f}" if found else ""))
    dest = Path(args.out) if args.out else src.with_name(src.stem + "_inspect.png")
    if not cv2.imwrite(str(dest), out[..., ::-1]):
        return _fail("inspect", f"cannot write {str(dest)!r}")
    print("\n".join(lines))
    print(f"wrote {dest}")
    return 0


def _calibrate(args) -> int:
    import numpy as np

    from afford.perception.calibration import calibrate_marker_to_affordance, marker_pose_in_image
    from afford.perception.camera import PinholeCamera
    from afford.perception.config import MarkerLayout, pose_to_spec

    try:
        obs = json.loads(Path(args.observations).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        return _fail("calibrate", f"cannot read observations {args.observations!r}: {exc}")
    if not isinstance(obs, list) or not obs:
        return _fail("calibrate", "observations must be a non-empty JSON list")
    if not args.marker_length > 0:
        return _fail("calibrate", f"--marker-length must be > 0 metres, got {args.marker_length}")
    base = Path(args.observations).parent
    X_WM, X_WA = [], []
    for k, o in enumerate(obs):
        try:
            if not isinstance(o, dict):
                raise ValueError(f"must be an object with image, camera and X_WA, got {o!r:.80}")
            missing = [f for f in ("image", "camera", "X_WA") if f not in o]
            if missing:
                raise ValueError(f"is missing {missing}")
            cam = PinholeCamera.load(base / o["camera"]) if isinstance(o["camera"], str) \
                else PinholeCamera.from_dict(o["camera"])
            img = _load_image(base / o["image"])
            X_WM.append(marker_pose_in_image(img, cam, args.marker_id, args.marker_length,
                                             args.dictionary, args.upright))
            X_WA.append(np.asarray(o["X_WA"], dtype=np.float64))
        except ValueError as exc:
            return _fail("calibrate", f"observation {k}: {exc}")
    try:
        cal = calibrate_marker_to_affordance(X_WM, X_WA)
    except ValueError as exc:
        return _fail("calibrate", str(exc))
    spec = pose_to_spec(cal.X_MA)
    layout = MarkerLayout.from_dict({
        "tracker": {"dictionary": args.dictionary},
        "objects": {args.object: {
            "markers": [{"id": args.marker_id, "length": args.marker_length}],
            "affordances": [{"name": args.affordance, **spec}]}}})
    toml = layout.to_toml()
    print(f"X_MA from {len(obs)} observation(s): xyz {np.round(spec['xyz'], 5).tolist()} m, "
          f"quat_wxyz {np.round(spec['quat_wxyz'], 5).tolist()}")
    print(f"residuals: {np.round(cal.residual_mm, 2).tolist()} mm, "
          f"{np.round(cal.residual_deg, 2).tolist()} deg")
    if args.out:
        output_file(args.out, "--out").write_text(toml)
        print(f"wrote {args.out}")
    else:
        print(toml)
    return 0
