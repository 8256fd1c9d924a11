"""Foxglove / RViz visuals: meshes and the camera as visualization_msgs markers.

Meshes go inline as TRIANGLE_LIST markers, so a bag shows them with no files beside it.
Display meshes are capped in size (their convex hull stands in for a very large model):
this is for looking at, never for computing.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from grasp_eval_ros.messages import T_to_pose

MAX_DISPLAY_FACES = 6000

GT_COLOR = (0.20, 0.80, 0.30, 0.55)        # ground truth: green, translucent
ESTIMATE_COLOR = (0.95, 0.45, 0.10, 0.85)  # estimate: orange


def display_triangles(vertices_m: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F*3, 3) triangle corner list of a mesh, reduced to its hull when very large."""
    vertices_m, faces = np.asarray(vertices_m, dtype=float), np.asarray(faces, dtype=int)
    if len(faces) > MAX_DISPLAY_FACES:
        import trimesh

        hull = trimesh.Trimesh(vertices_m, faces, process=False).convex_hull
        vertices_m, faces = hull.vertices, hull.faces
    return vertices_m[faces.reshape(-1)]


def mesh_marker(triangles_m: np.ndarray, *, frame_id: str, ns: str, marker_id: int,
                rgba: tuple[float, float, float, float], T: np.ndarray | None = None,
                frame_locked: bool = False) -> Marker:
    """A TRIANGLE_LIST marker of triangle corners (metres) at pose `T` in `frame_id`."""
    m = Marker()
    m.header.frame_id, m.ns, m.id = frame_id, ns, marker_id
    m.type, m.action = Marker.TRIANGLE_LIST, Marker.ADD
    m.pose = T_to_pose(np.eye(4) if T is None else T)
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in triangles_m]
    m.frame_locked = frame_locked
    return m


def camera_marker(K: np.ndarray, width: int = 640, height: int = 480, *, frame_id: str = "camera",
                  depth_m: float = 0.15) -> Marker:
    """The camera's viewing frustum (LINE_LIST) in its optical frame (z forward)."""
    K = np.asarray(K, dtype=float).reshape(3, 3)
    corners = []
    for u, v in ((0, 0), (width, 0), (width, height), (0, height)):
        x = (u - K[0, 2]) / K[0, 0] * depth_m
        y = (v - K[1, 2]) / K[1, 1] * depth_m
        corners.append((x, y, depth_m))
    segments = []
    for i, c in enumerate(corners):
        segments += [(0.0, 0.0, 0.0), c, c, corners[(i + 1) % 4]]
    m = Marker()
    m.header.frame_id, m.ns, m.id = frame_id, "camera", 0
    m.type, m.action = Marker.LINE_LIST, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 0.003
    m.color = ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
    m.points = [Point(x=x, y=y, z=z) for x, y, z in segments]
    return m


def text_marker(text: str, *, frame_id: str, ns: str, marker_id: int, position: tuple[float, float, float],
                height_m: float = 0.03) -> Marker:
    m = Marker()
    m.header.frame_id, m.ns, m.id = frame_id, ns, marker_id
    m.type, m.action = Marker.TEXT_VIEW_FACING, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = position
    m.pose.orientation.w = 1.0
    m.scale.z = height_m
    m.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    m.text = text
    return m
