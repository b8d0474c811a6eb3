"""The 3D view of a step: each env's platoon as boxes on the road (coloured by spacing error) and the V2V
links its receivers used (delivered / lost), as foxglove.SceneUpdate plus the foxglove.FrameTransforms it needs.

Frames: `world` -> `env<e>` (the road of env e, x along the road, offset `lane_spacing_m` per env
so a vector run's platoons lie side by side) -> `env<e>/leader` (moves with the leader: a 3D panel
that follows it keeps the platoon in view). Topics: `/scene/env<e>` (one SceneUpdate per env step)
and `/tf` (one FrameTransforms per env step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import orjson

from dct.step_arrays import StepArrays

SCENE_TOPIC = "/scene/env{}"
TF_TOPIC = "/tf"
_SCENE_SCHEMA, _TF_SCHEMA = "foxglove.SceneUpdate", "foxglove.FrameTransforms"
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}
_LEADER = {"r": 0.2, "g": 0.45, "b": 1.0, "a": 1.0}
_UNTRACKED = {"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0}
_DELIVERED = {"r": 0.1, "g": 0.85, "b": 0.3, "a": 0.9}
_LOST = {"r": 1.0, "g": 0.15, "b": 0.1, "a": 0.9}
_WHITE = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}
_EMPTY = {k: [] for k in ("metadata", "arrows", "spheres", "cylinders", "triangles", "models")}


def _time(ns: int) -> dict:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def error_colors(spacing_error_m: np.ndarray, full_scale_m: float) -> np.ndarray:
    """|spacing error| -> RGB (..., 3): green at 0, yellow at half `full_scale_m`, red from full scale on."""
    x = np.clip(np.abs(spacing_error_m) / full_scale_m, 0.0, 1.0)
    return np.stack([np.minimum(1.0, 2.0 * x), np.minimum(1.0, 2.0 * (1.0 - x)), np.zeros_like(x)], axis=-1)


@dataclass(frozen=True)
class ScenePainter:
    """Turns StepArrays into the scene messages of every active env (see the module docstring)."""

    length_m: float
    width_m: float = 1.8
    height_m: float = 1.5
    lane_spacing_m: float = 6.0
    error_full_scale_m: float = 3.0  # |spacing error| drawn full red

    def encode(self, arrays: StepArrays, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        """(topic, schema name, JSON bytes) of the scene and transforms of every active env."""
        n_envs = arrays.episode.shape[0]
        active = range(n_envs) if arrays.active is None else np.flatnonzero(arrays.active).tolist()
        stamp = _time(stamp_ns)
        centre_x = (np.asarray(arrays.position_m, dtype=np.float64) - self.length_m / 2).tolist()
        leader_x = np.asarray(arrays.position_m, dtype=np.float64)[:, 0].tolist()
        rgb = error_colors(np.nan_to_num(arrays.spacing_error_m, nan=0.0), self.error_full_scale_m).tolist()
        tracked = (~np.isnan(arrays.spacing_error_m)).tolist()
        used = np.asarray(arrays.adjacency) != 0
        lost = np.asarray(arrays.dropped, dtype=bool)
        out = []
        for e in active:
            frame = f"env{e}"
            out.append((SCENE_TOPIC.format(e), _SCENE_SCHEMA, orjson.dumps(
                self._update(frame, stamp, centre_x[e], rgb[e], tracked[e], used[e], lost[e])
            )))
            out.append((TF_TOPIC, _TF_SCHEMA, orjson.dumps({"transforms": [
                self._transform(stamp, "world", frame, 0.0, e * self.lane_spacing_m),
                self._transform(stamp, frame, f"{frame}/leader", leader_x[e], 0.0),
            ]})))
        return out

    @staticmethod
    def _transform(stamp: dict, parent: str, child: str, x: float, y: float) -> dict:
        return {
            "timestamp": stamp, "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": 0.0}, "rotation": _IDENTITY,
        }

    def _update(
        self, frame: str, stamp: dict, centre_x: list, rgb: list, tracked: list, used: np.ndarray, lost: np.ndarray
    ) -> dict:
        z = self.height_m / 2
        size = {"x": self.length_m, "y": self.width_m, "z": self.height_m}
        cubes, texts = [], []
        for i, x in enumerate(centre_x):
            if i == 0:
                color = _LEADER
            elif tracked[i]:
                color = {"r": rgb[i][0], "g": rgb[i][1], "b": rgb[i][2], "a": 1.0}
            else:
                color = _UNTRACKED
            pose = {"position": {"x": x, "y": 0.0, "z": z}, "orientation": _IDENTITY}
            cubes.append({"pose": pose, "size": size, "color": color})
            label = {"position": {"x": x, "y": 0.0, "z": self.height_m + 0.6}, "orientation": _IDENTITY}
            texts.append({"pose": label, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                          "color": _WHITE, "text": "L" if i == 0 else f"CAV{i}"})
        senders, receivers = np.nonzero(used)
        delivered_pts, lost_pts = [], []
        for s, r in zip(senders.tolist(), receivers.tolist(), strict=True):
            # an arc over the road from the sender's roof to the receiver's, higher for longer hops
            xs, xr = centre_x[s], centre_x[r]
            top = {"x": (xs + xr) / 2, "y": 0.0, "z": self.height_m + 0.5 + 0.4 * abs(s - r)}
            a = {"x": xs, "y": 0.0, "z": self.height_m}
            b = {"x": xr, "y": 0.0, "z": self.height_m}
            (lost_pts if lost[s, r] else delivered_pts).extend((a, top, top, b))
        lines = [
            {"type": 2, "pose": _ORIGIN, "thickness": 0.15, "scale_invariant": False, "points": pts, "color": c}
            for pts, c in ((delivered_pts, _DELIVERED), (lost_pts, _LOST))
            if pts
        ]
        entity = {
            "timestamp": stamp, "frame_id": frame, "id": "platoon", "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "cubes": cubes, "lines": lines, "texts": texts, **_EMPTY,
        }
        return {"deletions": [], "entities": [entity]}
