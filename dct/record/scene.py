"""The 3D view of a step: each env's road, its platoon as boxes of the vehicle length (coloured by
spacing error), the gaps between them and the V2V links its receivers used (delivered / lost), as
foxglove.SceneUpdate plus the foxglove.FrameTransforms it needs.

The messages are built with foxglove-sdk's types and written protobuf-encoded with the schemas that
package publishes (`foxglove.messages.<Type>.get_schema()`): the viewer reads them with the very
definitions it knows, so a field it expects can never be missing.

Frames: `world` -> `env<e>` (the road of env e, x along the road, offset `lane_spacing_m` per env
so a vector run's platoons lie side by side) -> `env<e>/leader` (moves with the leader: a 3D panel
that follows it keeps the platoon in view). Topics: `/scene/env<e>` (one SceneUpdate per env step)
and `/tf` (one FrameTransforms per env step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from foxglove import messages as fm

from dct.step_arrays import StepArrays

SCENE_TOPIC = "/scene/env{}"
TF_TOPIC = "/tf"
SCENE_SCHEMA, TF_SCHEMA = "foxglove.SceneUpdate", "foxglove.FrameTransforms"
ENCODING = "protobuf"  # the encoding of foxglove-sdk's schemas and of what its types encode to
_ROAD_MARGIN_M = 40.0  # road drawn beyond the leader's front and the last vehicle's rear
_ROAD_WIDTH_M = 3.7  # one lane

_IDENTITY = fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)  # the protobuf default (all 0) is no rotation at all
_ORIGIN = fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0), orientation=_IDENTITY)
_LEADER = fm.Color(r=0.2, g=0.45, b=1.0, a=1.0)
_UNTRACKED = fm.Color(r=0.6, g=0.6, b=0.6, a=1.0)
_DELIVERED = fm.Color(r=0.1, g=0.85, b=0.3, a=0.9)
_LOST = fm.Color(r=1.0, g=0.15, b=0.1, a=0.9)
_WHITE = fm.Color(r=1.0, g=1.0, b=1.0, a=1.0)
_ROAD = fm.Color(r=0.25, g=0.25, b=0.27, a=1.0)
_MARKING = fm.Color(r=0.9, g=0.9, b=0.9, a=0.8)
_FOREVER = fm.Duration(sec=0, nsec=0)  # lifetime 0: shown until replaced by the next step's entity
_LINE_LIST = fm.LinePrimitiveLineType.LineList


def published_schema(name: str) -> fm.Schema:
    """foxglove-sdk's schema of a foxglove.<Type> message (name, encoding, serialized descriptor)."""
    return getattr(fm, name.removeprefix("foxglove.")).get_schema()


def error_colors(spacing_error_m: np.ndarray, full_scale_m: float) -> np.ndarray:
    """|spacing error| -> RGB (..., 3): green at 0, yellow at half `full_scale_m`, red from full scale on."""
    x = np.clip(np.abs(spacing_error_m) / full_scale_m, 0.0, 1.0)
    return np.stack([np.minimum(1.0, 2.0 * x), np.minimum(1.0, 2.0 * (1.0 - x)), np.zeros_like(x)], axis=-1)


def _point(x: float, z: float) -> fm.Point3:
    return fm.Point3(x=x, y=0.0, z=z)


@dataclass(frozen=True)
class ScenePainter:
    """Turns StepArrays into the scene messages of every active env (see the module docstring)."""

    length_m: float
    width_m: float = 1.8
    height_m: float = 1.5
    lane_spacing_m: float = 6.0
    error_full_scale_m: float = 3.0  # |spacing error| drawn full red
    _size: fm.Vector3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # one Vector3 shared by every vehicle box: the sdk's types are immutable, so sharing is safe
        object.__setattr__(self, "_size", fm.Vector3(x=self.length_m, y=self.width_m, z=self.height_m))

    def encode(self, arrays: StepArrays, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        """(topic, schema name, protobuf bytes) of the scene and transforms of every active env."""
        n_envs = arrays.episode.shape[0]
        active = range(n_envs) if arrays.active is None else np.flatnonzero(arrays.active).tolist()
        position = np.asarray(arrays.position_m, dtype=np.float64)
        error = np.asarray(arrays.spacing_error_m, dtype=np.float64)
        used = np.asarray(arrays.adjacency) != 0
        lost = np.asarray(arrays.dropped, dtype=bool)
        out = []
        for e in active:
            out += self.env_messages(e, position[e], error[e], used[e], lost[e], stamp_ns)
        return out

    def env_messages(
        self, env: int, position_m: np.ndarray, spacing_error_m: np.ndarray, used: np.ndarray, lost: np.ndarray,
        stamp_ns: int,
    ) -> list[tuple[str, str, bytes]]:
        """The SceneUpdate and FrameTransforms of one env: front-bumper positions and spacing errors per
        vehicle (NaN: no predecessor), which links each receiver used and which were lost ([sender, receiver])."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = fm.Timestamp(sec=sec, nsec=nsec)
        front_x = position_m.tolist()
        centre_x = (position_m - self.length_m / 2).tolist()
        rgb = error_colors(np.nan_to_num(spacing_error_m, nan=0.0), self.error_full_scale_m).tolist()
        tracked = (~np.isnan(spacing_error_m)).tolist()
        frame = f"env{env}"
        update = self._update(frame, stamp, centre_x, front_x, rgb, tracked, used, lost)
        transforms = fm.FrameTransforms(transforms=[
            self._transform(stamp, "world", frame, 0.0, env * self.lane_spacing_m),
            self._transform(stamp, frame, f"{frame}/leader", front_x[0], 0.0),
        ])
        return [(SCENE_TOPIC.format(env), SCENE_SCHEMA, update.encode()), (TF_TOPIC, TF_SCHEMA, transforms.encode())]

    @staticmethod
    def _transform(stamp: fm.Timestamp, parent: str, child: str, x: float, y: float) -> fm.FrameTransform:
        return fm.FrameTransform(
            timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
            translation=fm.Vector3(x=x, y=y, z=0.0), rotation=_IDENTITY,
        )

    def _entity(self, frame: str, stamp: fm.Timestamp, name: str, **primitives) -> fm.SceneEntity:
        return fm.SceneEntity(timestamp=stamp, frame_id=frame, id=name, lifetime=_FOREVER, **primitives)

    def _road(self, frame: str, stamp: fm.Timestamp, front_x: list) -> fm.SceneEntity:
        """A strip of lane under the platoon (the road has no end: it is redrawn around it every step)."""
        lo, hi = front_x[-1] - self.length_m - _ROAD_MARGIN_M, front_x[0] + _ROAD_MARGIN_M
        surface = fm.CubePrimitive(
            pose=fm.Pose(position=fm.Vector3(x=(lo + hi) / 2, y=0.0, z=-0.03), orientation=_IDENTITY),
            size=fm.Vector3(x=hi - lo, y=_ROAD_WIDTH_M, z=0.05), color=_ROAD,
        )
        edge = _ROAD_WIDTH_M / 2
        markings = fm.LinePrimitive(
            type=_LINE_LIST, pose=_ORIGIN, thickness=0.12, scale_invariant=False, color=_MARKING,
            points=[fm.Point3(x=x, y=y, z=0.0) for y in (-edge, edge) for x in (lo, hi)],
        )
        return self._entity(frame, stamp, "road", cubes=[surface], lines=[markings])

    def _update(
        self, frame: str, stamp: fm.Timestamp, centre_x: list, front_x: list, rgb: list, tracked: list,
        used: np.ndarray, lost: np.ndarray,
    ) -> fm.SceneUpdate:
        z = self.height_m / 2
        colors, cubes, texts = [], [], []
        for i, x in enumerate(centre_x):
            if i == 0:
                color = _LEADER
            elif tracked[i]:
                color = fm.Color(r=rgb[i][0], g=rgb[i][1], b=rgb[i][2], a=1.0)
            else:
                color = _UNTRACKED
            colors.append(color)
            pose = fm.Pose(position=fm.Vector3(x=x, y=0.0, z=z), orientation=_IDENTITY)
            cubes.append(fm.CubePrimitive(pose=pose, size=self._size, color=color))
            label = fm.Pose(position=fm.Vector3(x=x, y=0.0, z=self.height_m + 0.6), orientation=_IDENTITY)
            texts.append(fm.TextPrimitive(pose=label, billboard=True, font_size=14.0, scale_invariant=True,
                                          color=_WHITE, text="L" if i == 0 else f"CAV{i}"))
        # each follower's gap: its front bumper to its predecessor's rear, in the follower's colour
        gap_points, gap_colors = [], []
        for i in range(1, len(front_x)):
            gap_points += [_point(front_x[i], 0.3), _point(front_x[i - 1] - self.length_m, 0.3)]
            gap_colors += [colors[i], colors[i]]
        senders, receivers = np.nonzero(used)
        delivered_pts, lost_pts = [], []
        for s, r in zip(senders.tolist(), receivers.tolist(), strict=True):
            # an arc over the road from the sender's roof to the receiver's, higher for longer hops
            xs, xr = centre_x[s], centre_x[r]
            top = _point((xs + xr) / 2, self.height_m + 0.5 + 0.4 * abs(s - r))
            (lost_pts if lost[s, r] else delivered_pts).extend((_point(xs, self.height_m), top, top,
                                                                _point(xr, self.height_m)))
        links = [
            fm.LinePrimitive(type=_LINE_LIST, pose=_ORIGIN, thickness=0.15, scale_invariant=False, points=pts,
                             color=c)
            for pts, c in ((delivered_pts, _DELIVERED), (lost_pts, _LOST))
            if pts
        ]
        gaps = fm.LinePrimitive(type=_LINE_LIST, pose=_ORIGIN, thickness=0.25, scale_invariant=False,
                                points=gap_points, color=_WHITE, colors=gap_colors)
        return fm.SceneUpdate(entities=[
            self._road(frame, stamp, front_x),
            self._entity(frame, stamp, "platoon", cubes=cubes, texts=texts),
            self._entity(frame, stamp, "gaps", lines=[gaps]),
            self._entity(frame, stamp, "links", lines=links),
        ])
