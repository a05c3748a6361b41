"""JSON Schemas of the few Foxglove well-known schemas the logs use (JSON encoding).

Foxglove and Lichtblick recognise a well-known schema by the schema *name*
(``foxglove.PoseInFrame`` ...) and accept it in any supported encoding, JSON included.
Timestamps are ``{"sec", "nsec"}`` of the simulated time; quaternions are (x, y, z, w).
Written from the published field lists (foxglove-sdk ``schemas/``), trimmed to the fields used.
"""

from __future__ import annotations

__all__ = ["TIME", "VECTOR3", "QUATERNION", "POSE", "POSE_IN_FRAME", "POSES_IN_FRAME", "FRAME_TRANSFORM"]

TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}

VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyz"},
    "required": list("xyz"),
}

QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyzw"},
    "required": list("xyzw"),
}

POSE = {
    "title": "foxglove.Pose",
    "type": "object",
    "properties": {"position": VECTOR3, "orientation": QUATERNION},
    "required": ["position", "orientation"],
}

POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "frame_id": {"type": "string"},
        "pose": POSE,
    },
    "required": ["timestamp", "frame_id", "pose"],
}

POSES_IN_FRAME = {
    "title": "foxglove.PosesInFrame",
    "description": "An array of timestamped poses for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "frame_id": {"type": "string"},
        "poses": {"type": "array", "items": POSE},
    },
    "required": ["timestamp", "frame_id", "poses"],
}

FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": VECTOR3,
        "rotation": QUATERNION,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}
