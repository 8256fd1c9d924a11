"""The embedded demo dataset: a small, synthetic BOP-format ``ycbv`` built from code.

The official YCB-V meshes and ground truth are not redistributable here, so the demo uses
proxy solids of the seven study objects (2, 3, 4, 5, 8, 9, 12) with the real objects'
bounding boxes: three boxes, a cylinder, two bottles and a rounded can. Each proxy sits
in its object frame the way the BOP model does (same axes, bbox min/size as in
models_info.json of the real model, mm).

``make_demo_dataset(out)`` writes ``out/ycbv/`` (the directory is named like the real
dataset, so ``BopDataset(out / "ycbv").name == "ycbv"``)::

    ycbv/README.txt
    ycbv/models/models_info.json, obj_0000NN.ply   (watertight, mm, binary PLY)
    ycbv/test/0000SS/scene_gt.json, scene_gt_info.json, scene_camera.json
    ycbv/test_targets_bop19.json

Scenes: objects rest on a table plane (world z = 0, z up) on one of their stable faces,
at random positions and yaw without touching each other (footprint circles do not
overlap); each image looks at them from 0.6-1.0 m at 30-60 degrees below the horizon,
with the YCB-V intrinsics. visib_fract comes from a coarse z-buffer of surface samples
(quarter resolution): visible samples' pixels over the object's own pixels inside the
image, the BOP definition at low resolution. No RGB or depth images are written.

Everything is a function of ``seed``: the same seed gives byte-identical files.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# ---------------------------------------------------------------------------- object facts

# Facts about the real YCB-V models (mm): bbox min and size per axis and the BOP diameter,
# from public sources (see the project's data notes). Only the bbox shapes the proxies;
# the diameter written to models_info.json is recomputed from each proxy.
@dataclass(frozen=True)
class ObjectFacts:
    obj_id: int
    name: str
    shape: str           # "box", "cylinder", "bottle", "rounded_can"
    bbox_min: tuple[float, float, float]
    bbox_size: tuple[float, float, float]
    real_diameter: float
    rest_up_axes: tuple[str, ...]  # model axes that may point up when resting on a table


# One entry per YCB-V study object (ids as grasp_eval_core.study.YCBV_OBJECTS).
YCBV_FACTS: dict[int, ObjectFacts] = {f.obj_id: f for f in (
    ObjectFacts(2, "003_cracker_box", "box", (-35.865, -81.9885, -106.743),
                (71.73, 163.977, 213.486), 269.573, ("+z", "-z", "+x", "-x", "+y")),
    ObjectFacts(3, "004_sugar_box", "box", (-24.772, -47.024, -88.0075),
                (49.544, 94.048, 176.015), 198.377, ("+z", "-z", "+x", "-x", "+y")),
    ObjectFacts(4, "005_tomato_soup_can", "cylinder", (-33.927, -33.875, -51.0185),
                (67.854, 67.75, 102.037), 120.543, ("+z", "-z", "+x")),
    ObjectFacts(5, "006_mustard_bottle", "bottle", (-48.575, -33.31, -95.704),
                (97.15, 66.62, 191.408), 196.463, ("+z", "+y", "-y")),
    ObjectFacts(8, "009_gelatin_box", "box", (-44.6775, -50.5545, -15.06),
                (89.355, 101.109, 30.12), 114.053, ("+z", "-z", "+x")),
    ObjectFacts(9, "010_potted_meat_can", "rounded_can", (-51.0615, -30.161, -41.8185),
                (102.123, 60.322, 83.637), 129.54, ("+z", "-z", "+y", "-y")),
    ObjectFacts(12, "021_bleach_cleanser", "bottle", (-51.203, -33.856, -125.32),
                (102.406, 67.712, 250.64), 259.566, ("+z", "+y", "-y")),
)}

# YCB-V test camera (640 x 480).
YCBV_K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
IMAGE_SIZE = (640, 480)
DEPTH_SCALE = 0.1
FIRST_SCENE_ID = 48  # YCB-V test scenes are 48-59
N_RING = 48          # vertices per cross-section ring (multiple of 4: bbox exact)

# ---------------------------------------------------------------------------- proxy meshes


def _superellipse_ring(a: float, b: float, n: float, z: float, center=(0.0, 0.0)) -> np.ndarray:
    """Ring of N_RING points of |x/a|^n + |y/b|^n = 1 at height z (n=2 ellipse, large n
    a rounded rectangle); points at 0, 90, 180, 270 deg hit the extremes exactly."""
    th = np.arange(N_RING) * (2 * np.pi / N_RING)
    c, s = np.cos(th), np.sin(th)
    # Snap the quarter points so the bbox is exact despite round-off in cos/sin.
    c[np.isclose(c, 0, atol=1e-12)] = 0.0
    s[np.isclose(s, 0, atol=1e-12)] = 0.0
    x = center[0] + a * np.sign(c) * np.abs(c) ** (2.0 / n)
    y = center[1] + b * np.sign(s) * np.abs(s) ** (2.0 / n)
    return np.column_stack([x, y, np.full(N_RING, z)])


def _loft(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Closed solid through stacked rings (bottom to top), capped with fans at both ends.
    Faces are wound counter-clockwise seen from outside (outward normals)."""
    m = N_RING
    verts = [np.concatenate(rings)]
    faces = []
    for k in range(len(rings) - 1):
        lo, hi = k * m, (k + 1) * m
        for i in range(m):
            j = (i + 1) % m
            faces.append((lo + i, lo + j, hi + j))
            faces.append((lo + i, hi + j, hi + i))
    n_ring_verts = len(rings) * m
    bottom = n_ring_verts
    top = n_ring_verts + 1
    verts.append([[rings[0][:, 0].mean(), rings[0][:, 1].mean(), rings[0][0, 2]],
                  [rings[-1][:, 0].mean(), rings[-1][:, 1].mean(), rings[-1][0, 2]]])
    last = (len(rings) - 1) * m
    for i in range(m):
        j = (i + 1) % m
        faces.append((bottom, j, i))
        faces.append((top, last + i, last + j))
    return np.concatenate([np.asarray(v, float) for v in verts]), np.array(faces, dtype=np.int64)


def _box(size) -> tuple[np.ndarray, np.ndarray]:
    sx, sy, sz = (s / 2 for s in size)
    v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    # Two triangles per face, outward winding (vertex index = 4*ix + 2*iy + iz).
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5),   # -x, +x
         (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),   # -y, +y
         (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]   # -z, +z
    return v, np.array(f, dtype=np.int64)


def _proxy_geometry(facts: ObjectFacts) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (mm, object frame) and faces of an object's proxy solid."""
    sx, sy, sz = facts.bbox_size
    a, b, h = sx / 2, sy / 2, sz / 2
    if facts.shape == "box":
        v, f = _box(facts.bbox_size)
    elif facts.shape == "cylinder":
        v, f = _loft([_superellipse_ring(a, b, 2.0, -h), _superellipse_ring(a, b, 2.0, h)])
    elif facts.shape == "rounded_can":
        # Rounded-rectangle prism with a slightly narrower lid rim band.
        v, f = _loft([_superellipse_ring(a, b, 5.0, -h),
                      _superellipse_ring(a, b, 5.0, h - 6.0),
                      _superellipse_ring(a - 2.0, b - 2.0, 5.0, h)])
    elif facts.shape == "bottle":
        # Rounded body, a shoulder that narrows into a neck and a cap: a squeeze bottle.
        # Heights as fractions of the total; the neck makes the solid non-convex.
        neck_r = 0.16 * sy
        cap_r = 0.22 * sy
        profile = [(0.00, a * 0.96, b * 0.96, 4.0), (0.02, a, b, 4.0), (0.62, a, b, 4.0),
                   (0.70, a * 0.85, b * 0.88, 3.0), (0.78, a * 0.45, b * 0.55, 2.5),
                   (0.82, neck_r, neck_r, 2.0), (0.86, neck_r, neck_r, 2.0),
                   (0.86, cap_r, cap_r, 2.0), (1.00, cap_r, cap_r, 2.0)]
        rings = [_superellipse_ring(ra, rb, n, -h + frac * sz) for frac, ra, rb, n in profile]
        # Two rings at the same height (neck -> cap step) are fine: the loft joins them by a
        # flat annulus, still a closed manifold.
        v, f = _loft(rings)
    else:
        raise ValueError(f"unknown proxy shape {facts.shape!r}")
    center = np.array(facts.bbox_min) + np.array(facts.bbox_size) / 2
    return v + center, f


def _diameter(vertices: np.ndarray) -> float:
    """Largest distance between two vertices (exact, over the convex hull's vertices)."""
    from scipy.spatial import ConvexHull

    hull = vertices[ConvexHull(vertices).vertices]
    d = np.linalg.norm(hull[:, None, :] - hull[None, :, :], axis=-1)
    return float(d.max())


def _write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary little-endian PLY (float64 xyz, uchar-count int32 faces); deterministic.
    Doubles keep the bbox exactly the real model's numbers."""
    header = ("ply\nformat binary_little_endian 1.0\ncomment synthetic grasp_eval demo proxy (mm)\n"
              f"element vertex {len(vertices)}\nproperty double x\nproperty double y\n"
              f"property double z\nelement face {len(faces)}\n"
              "property list uchar int vertex_indices\nend_header\n")
    body = np.asarray(vertices, dtype="<f8").tobytes()
    face_rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["i"] = faces
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(body)
        fh.write(face_rec.tobytes())


# ---------------------------------------------------------------------------- scenes

_UP = {"+z": np.eye(3),
       "-z": np.diag([1.0, -1.0, -1.0]),                              # 180 deg about x
       "+x": np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], float),     # -90 deg about y
       "-x": np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float),     # +90 deg about y
       "+y": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float),     # +90 deg about x
       "-y": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float)}     # -90 deg about x


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class _Placed:
    obj_id: int
    R_wo: np.ndarray
    t_wo: np.ndarray  # mm
    radius: float     # footprint circle around t_wo (xy)


def _place_objects(rng: np.random.Generator, obj_ids: list[int],
                   verts: dict[int, np.ndarray]) -> list[_Placed]:
    """Rest each object on the table (z = 0) on a stable face, without overlaps."""
    placed: list[_Placed] = []
    for obj_id in obj_ids:
        facts = YCBV_FACTS[obj_id]
        for _ in range(200):
            up = facts.rest_up_axes[int(rng.integers(len(facts.rest_up_axes)))]
            R = _rot_z(float(rng.uniform(-np.pi, np.pi))) @ _UP[up]
            v = verts[obj_id] @ R.T
            radius = float(np.linalg.norm(v[:, :2], axis=1).max())
            xy = rng.uniform(-170.0, 170.0, size=2) * np.array([1.0, 0.8])
            if all(np.linalg.norm(xy - p.t_wo[:2]) > radius + p.radius + 5.0 for p in placed):
                t = np.array([xy[0], xy[1], -float(v[:, 2].min())])
                placed.append(_Placed(obj_id, R, t, radius))
                break
    return placed


def _look_at(cam_pos: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (R, t) of an OpenCV camera (x right, y down, z forward)."""
    z = target - cam_pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ cam_pos


def _surface_samples(rng: np.random.Generator, v: np.ndarray, f: np.ndarray,
                     n: int) -> np.ndarray:
    """Area-weighted uniform surface samples (deterministic given rng)."""
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    idx = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])
    return np.einsum("nk,nkd->nd", w, tri[idx])


def _visibility(samples: list[np.ndarray], K: np.ndarray, down: int = 4) -> list[dict]:
    """Per object: visib_fract, pixel counts and boxes from a coarse z-buffer of surface
    samples (camera frame, mm). As in BOP, the object's own silhouette is counted on a
    canvas three times the image size (truncated parts count as not visible), visible
    pixels only inside the image."""
    W, H = IMAGE_SIZE[0] // down, IMAGE_SIZE[1] // down
    CW, CH = 3 * W, 3 * H  # canvas, image at offset (W, H)
    depth = np.full(CH * CW, np.inf)
    own_all = []
    for pts in samples:
        z = pts[:, 2]
        u = (K[0, 0] * pts[:, 0] / z + K[0, 2]) / down + W
        v = (K[1, 1] * pts[:, 1] / z + K[1, 2]) / down + H
        ok = (z > 0) & (u >= 0) & (u < CW) & (v >= 0) & (v < CH)
        own = np.full(CH * CW, np.inf)
        np.minimum.at(own, v[ok].astype(int) * CW + u[ok].astype(int), z[ok])
        np.minimum(depth, own, out=depth)
        own_all.append(own)
    cy, cx = np.divmod(np.arange(CH * CW), CW)
    in_image = (cx >= W) & (cx < 2 * W) & (cy >= H) & (cy < 2 * H)

    def bbox(m: np.ndarray) -> list[int]:
        if not m.any():
            return [-1, -1, -1, -1]
        xs, ys = (cx[m] - W) * down, (cy[m] - H) * down
        x0, y0 = int(xs.min()), int(ys.min())
        return [x0, y0, int(xs.max()) + down - x0, int(ys.max()) + down - y0]

    out = []
    for own in own_all:
        mask = np.isfinite(own)
        valid = mask & in_image
        visible = valid & (own <= depth)
        n_all, n_vis = int(mask.sum()), int(visible.sum())
        out.append({"bbox_obj": bbox(mask), "bbox_visib": bbox(visible),
                    "px_count_all": n_all * down * down,
                    "px_count_valid": int(valid.sum()) * down * down,
                    "px_count_visib": n_vis * down * down,
                    "visib_fract": 0.0 if n_all == 0 else n_vis / n_all})
    return out


def _camera_pose(rng: np.random.Generator, placed: list[_Placed],
                 verts: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A camera 0.6-1.0 m from the objects, 30-60 deg above the table. Of up to 50 draws,
    the first that sees every object whole is taken, else the one that sees most of them."""
    centre = np.mean([p.t_wo for p in placed], axis=0)
    pts_w = np.concatenate([verts[p.obj_id] @ p.R_wo.T + p.t_wo for p in placed])
    best, best_frac = None, -1.0
    for _ in range(50):
        dist = float(rng.uniform(600.0, 1000.0))
        elev = np.deg2rad(float(rng.uniform(30.0, 60.0)))
        azim = float(rng.uniform(-np.pi, np.pi))
        target = centre + np.array([*rng.uniform(-20.0, 20.0, size=2), 0.0])
        pos = target + dist * np.array([np.cos(elev) * np.cos(azim),
                                        np.cos(elev) * np.sin(azim), np.sin(elev)])
        R, t = _look_at(pos, target)
        pc = pts_w @ R.T + t
        u = YCBV_K[0, 0] * pc[:, 0] / pc[:, 2] + YCBV_K[0, 2]
        v = YCBV_K[1, 1] * pc[:, 1] / pc[:, 2] + YCBV_K[1, 2]
        frac = float(np.mean((u >= 0) & (u < IMAGE_SIZE[0]) & (v >= 0) & (v < IMAGE_SIZE[1])))
        if frac > best_frac:
            best, best_frac = (R, t), frac
        if frac == 1.0:
            break
    return best


def write_bop_json(path: Path, data) -> None:
    """One top-level entry per line, like BOP's files; fixed formatting so that files are
    byte-identical for one seed."""
    if isinstance(data, dict):
        body = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in data.items())
        text = "{\n" + body + "\n}\n"
    else:
        text = "[\n" + ",\n".join(f"  {json.dumps(v)}" for v in data) + "\n]\n"
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def flat(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a).ravel()]


README = """Synthetic demo dataset in BOP format, named like YCB-V ("ycbv"). NOT the real YCB-V.

Written by grasp_eval's make-demo-dataset (seed {seed}). Objects 2, 3, 4, 5, 8, 9, 12
(cracker box, sugar box, soup can, mustard bottle, gelatin box, potted meat can, bleach)
are proxy solids generated by code with the real models' bounding boxes (mm): three
boxes, a cylinder, two bottles and a rounded can. Ground-truth poses are random tabletop
arrangements seen from 0.6-1.0 m with the YCB-V camera intrinsics; visib_fract is a
coarse z-buffer estimate. There are no RGB or depth images. Use it to exercise the
pipeline, not to measure estimators.
"""


def write_bop_scene(root: Path, scene_id: int, scene_gt: dict, scene_info: dict, scene_cam: dict) -> Path:
    """One scene of the test split: ``test/<scene>/scene_{gt,gt_info,camera}.json``."""
    d = root / "test" / f"{scene_id:06d}"
    d.mkdir(parents=True, exist_ok=True)
    write_bop_json(d / "scene_gt.json", scene_gt)
    write_bop_json(d / "scene_gt_info.json", scene_info)
    write_bop_json(d / "scene_camera.json", scene_cam)
    return d


def write_proxy_models(models: Path) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """The study objects' proxy PLYs (mm) and models_info.json; returns vertices and faces."""
    models.mkdir(parents=True, exist_ok=True)
    verts: dict[int, np.ndarray] = {}
    faces: dict[int, np.ndarray] = {}
    info = {}
    for obj_id, facts in YCBV_FACTS.items():
        v, f = _proxy_geometry(facts)
        verts[obj_id], faces[obj_id] = v, f
        _write_ply(models / f"obj_{obj_id:06d}.ply", v, f)
        lo, hi = v.min(axis=0), v.max(axis=0)
        info[str(obj_id)] = {"diameter": _diameter(v),
                             **{f"min_{a}": float(lo[i]) for i, a in enumerate("xyz")},
                             **{f"size_{a}": float(hi[i] - lo[i]) for i, a in enumerate("xyz")}}
    write_bop_json(models / "models_info.json", info)
    return verts, faces


def make_demo_dataset(out: Path | str, seed: int = 0, n_scenes: int = 3,
                      images_per_scene: int = 4) -> Path:
    """Write the demo dataset under ``out/ycbv`` and return that dataset root."""
    if n_scenes < 1 or images_per_scene < 1:
        raise ValueError("n_scenes and images_per_scene must be >= 1")
    root = Path(out) / "ycbv"
    verts, faces = write_proxy_models(root / "models")
    rng = np.random.default_rng(seed)

    ids = list(YCBV_FACTS)
    targets = []
    for s in range(n_scenes):
        scene_id = FIRST_SCENE_ID + s
        # Every object appears in some scene; each scene holds 4-5 objects.
        must = [o for i, o in enumerate(ids) if i % n_scenes == s]
        others = [o for o in ids if o not in must]
        extra = list(rng.permutation(others)[: max(0, int(rng.integers(4, 6)) - len(must))])
        obj_ids = sorted(int(o) for o in must + extra)
        placed = _place_objects(rng, obj_ids, verts)
        samples_obj = {p.obj_id: _surface_samples(rng, verts[p.obj_id], faces[p.obj_id], 20000)
                       for p in placed}
        scene_gt, scene_info, scene_cam = {}, {}, {}
        for im_id in range(1, images_per_scene + 1):
            R_cw, t_cw = _camera_pose(rng, placed, verts)
            gts, cam_pts = [], []
            for p in placed:
                R = R_cw @ p.R_wo
                t = R_cw @ p.t_wo + t_cw
                gts.append({"cam_R_m2c": flat(R), "cam_t_m2c": flat(t), "obj_id": p.obj_id})
                cam_pts.append(samples_obj[p.obj_id] @ R.T + t)
            infos = _visibility(cam_pts, YCBV_K)
            scene_gt[str(im_id)] = gts
            scene_info[str(im_id)] = infos
            scene_cam[str(im_id)] = {"cam_K": flat(YCBV_K), "depth_scale": DEPTH_SCALE,
                                     "cam_R_w2c": flat(R_cw), "cam_t_w2c": flat(t_cw)}
            for g, inf in zip(gts, infos):
                # BOP19 targets list instances at least 10% visible.
                if inf["visib_fract"] >= 0.1:
                    targets.append({"im_id": im_id, "inst_count": 1, "obj_id": g["obj_id"],
                                    "scene_id": scene_id})
        write_bop_scene(root, scene_id, scene_gt, scene_info, scene_cam)
    write_bop_json(root / "test_targets_bop19.json", targets)
    (root / "README.txt").write_text(README.format(seed=seed), encoding="utf-8")
    return root
