"""The 3D view of a step: each env's road, its platoon as boxes of the vehicle length (coloured by
spacing error), the gaps between them and the V2V links its receivers used (delivered / lost), as
foxglove.SceneUpdate plus the foxglove.FrameTransforms it needs.

The messages are built with foxglove-sdk's types and written protobuf-encoded with the schemas that
package publishes (`foxglove.messages.<Type>.get_schema()`): the viewer reads them with the very
definitions it knows, so a field it expects can never be missing.

The painter draws the envs it is given (`envs`, record.scene_envs: env 0 unless a recipe picks
others), not every env of a vector run, so the scene costs the same at E = 42 as at E = 1.

Frames: `world` -> `env<e>` (the road of env e, x along the road, offset `lane_spacing_m` per env
so the drawn platoons lie side by side) -> `env<e>/leader` (moves with the leader: a 3D panel
that follows it keeps the platoon in view). Topics: `/scene/env<e>` (one SceneUpdate per env step)
and `/tf` (one FrameTransforms per env step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from foxglove import messages as fm

from dct.core.step_arrays import StepArrays

SCENE_TOPIC = "/scene/env{}"
TF_TOPIC = "/tf"
SCENE_SCHEMA, TF_SCHEMA = "foxglove.SceneUpdate", "foxglove.FrameTransforms"
ENCODING = "protobuf"  # the encoding of foxglove-sdk's schemas and of what its types encode to
_ROAD_MARGIN_M = 40.0  # road drawn beyond the leader's front and the last vehicle's rear
_ROAD_PER_VEHICLE_M = 40.0  # road behind the leader per follower: more than a vehicle and its gap take
_LEVELS = 61  # shades of the spacing-error colour scale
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
    """Turns StepArrays into the scene messages of the envs in `envs` (see the module docstring).

    Building the sdk's objects is most of the cost, so what does not move is built once: the error
    colours are `_LEVELS` shades (|spacing error| steps of full scale / (_LEVELS - 1), 5 cm at 3 m), the
    road is a strip in the leader's frame, and every box shares one size."""

    length_m: float
    envs: tuple[int, ...] = (0,)  # the envs drawn (record.scene_envs): the cost does not grow with E
    width_m: float = 1.8
    height_m: float = 1.5
    lane_spacing_m: float = 6.0
    error_full_scale_m: float = 3.0  # |spacing error| drawn full red
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the sdk's types are immutable, so one object may sit in many messages
        rgb = error_colors(np.linspace(0.0, self.error_full_scale_m, _LEVELS), self.error_full_scale_m).tolist()
        self._cache["shades"] = [fm.Color(r=r, g=g, b=b, a=1.0) for r, g, b in rgb] + [_UNTRACKED, _LEADER]
        self._cache["size"] = fm.Vector3(x=self.length_m, y=self.width_m, z=self.height_m)

    def shade_indices(self, spacing_error_m: np.ndarray) -> np.ndarray:
        """(..., N) spacing errors -> index into the shades: 0.._LEVELS-1 by |error|, _LEVELS where
        NaN (no predecessor), _LEVELS + 1 for the leader (index 0 of the last axis)."""
        x = np.abs(np.asarray(spacing_error_m, dtype=np.float64)) / self.error_full_scale_m
        level = np.rint(np.minimum(x, 1.0) * (_LEVELS - 1))
        level = np.where(np.isnan(x), _LEVELS, level).astype(np.int64)
        level[..., 0] = _LEVELS + 1
        return level

    def draws(self, env: int) -> bool:
        """Whether env `env` is one the painter draws."""
        return env in self.envs

    def encode(self, arrays: StepArrays, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        """(topic, schema name, protobuf bytes) of the scene and transforms of each drawn env (`envs`)
        that the step has and logs (`active`); only those envs' arrays are read."""
        n_envs = arrays.episode.shape[0]
        out = []
        for e in self.envs:
            if e >= n_envs or (arrays.active is not None and not arrays.active[e]):
                continue
            out += self.env_messages(e, arrays.position_m[e], arrays.spacing_error_m[e],
                                     np.asarray(arrays.adjacency[e]) != 0, np.asarray(arrays.dropped[e], dtype=bool),
                                     stamp_ns)
        return out

    def env_messages(
        self, env: int, position_m: np.ndarray, spacing_error_m: np.ndarray, used: np.ndarray, lost: np.ndarray,
        stamp_ns: int,
    ) -> list[tuple[str, str, bytes]]:
        """The SceneUpdate and FrameTransforms of one env: front-bumper positions and spacing errors per
        vehicle (NaN: no predecessor), which links each receiver used and which were lost ([sender, receiver])."""
        shade = self.shade_indices(spacing_error_m).tolist()
        return self._env(env, np.asarray(position_m, dtype=np.float64).tolist(), shade, used, lost, stamp_ns)

    def _env(
        self, env: int, front_x: list, shade: list, used: np.ndarray, lost: np.ndarray, stamp_ns: int
    ) -> list[tuple[str, str, bytes]]:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = fm.Timestamp(sec=sec, nsec=nsec)
        frame = f"env{env}"
        update = self._update(frame, stamp, front_x, shade, used, lost)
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

    @staticmethod
    def _entity(frame: str, stamp: fm.Timestamp, name: str, locked: bool = False, **primitives) -> fm.SceneEntity:
        return fm.SceneEntity(timestamp=stamp, frame_id=frame, id=name, lifetime=_FOREVER, frame_locked=locked,
                              **primitives)

    def _road(self, n_vehicles: int) -> dict:
        """The road's primitives in the leader's frame: a strip of lane from _ROAD_MARGIN_M ahead of the
        leader to _ROAD_PER_VEHICLE_M per follower behind it, with its edge markings."""
        key = ("road", n_vehicles)
        if key not in self._cache:
            lo, hi = -self.length_m - (n_vehicles - 1) * _ROAD_PER_VEHICLE_M - _ROAD_MARGIN_M, _ROAD_MARGIN_M
            surface = fm.CubePrimitive(
                pose=fm.Pose(position=fm.Vector3(x=(lo + hi) / 2, y=0.0, z=-0.03), orientation=_IDENTITY),
                size=fm.Vector3(x=hi - lo, y=_ROAD_WIDTH_M, z=0.05), color=_ROAD,
            )
            edge = _ROAD_WIDTH_M / 2
            markings = fm.LinePrimitive(
                type=_LINE_LIST, pose=_ORIGIN, thickness=0.12, scale_invariant=False, color=_MARKING,
                points=[fm.Point3(x=x, y=y, z=0.0) for y in (-edge, edge) for x in (lo, hi)],
            )
            self._cache[key] = {"cubes": [surface], "lines": [markings]}
        return self._cache[key]

    def _update(
        self, frame: str, stamp: fm.Timestamp, front_x: list, shade: list, used: np.ndarray, lost: np.ndarray
    ) -> fm.SceneUpdate:
        shades, size, half, roof = self._cache["shades"], self._cache["size"], self.length_m / 2, self.height_m
        centre_x = [x - half for x in front_x]
        colors = [shades[k] for k in shade]
        cubes, texts = [], []
        for i, x in enumerate(centre_x):
            pose = fm.Pose(position=fm.Vector3(x=x, y=0.0, z=roof / 2), orientation=_IDENTITY)
            cubes.append(fm.CubePrimitive(pose=pose, size=size, color=colors[i]))
            label = fm.Pose(position=fm.Vector3(x=x, y=0.0, z=roof + 0.6), orientation=_IDENTITY)
            texts.append(fm.TextPrimitive(pose=label, billboard=True, font_size=14.0, scale_invariant=True,
                                          color=_WHITE, text="L" if i == 0 else f"CAV{i}"))
        # each follower's gap: its front bumper to its predecessor's rear, in the follower's colour
        gap_points, gap_colors = [], []
        for i in range(1, len(front_x)):
            gap_points += [_point(front_x[i], 0.3), _point(front_x[i - 1] - self.length_m, 0.3)]
            gap_colors += [colors[i], colors[i]]
        senders, receivers = np.nonzero(used)
        delivered_pts, lost_pts = [], []
        roofs = [_point(x, roof) for x in centre_x]
        for s, r in zip(senders.tolist(), receivers.tolist(), strict=True):
            # an arc over the road from the sender's roof to the receiver's, higher for longer hops
            top = _point((centre_x[s] + centre_x[r]) / 2, roof + 0.5 + 0.4 * abs(s - r))
            (lost_pts if lost[s, r] else delivered_pts).extend((roofs[s], top, top, roofs[r]))
        links = [
            fm.LinePrimitive(type=_LINE_LIST, pose=_ORIGIN, thickness=0.15, scale_invariant=False, points=pts,
                             color=c)
            for pts, c in ((delivered_pts, _DELIVERED), (lost_pts, _LOST))
            if pts
        ]
        gaps = fm.LinePrimitive(type=_LINE_LIST, pose=_ORIGIN, thickness=0.25, scale_invariant=False,
                                points=gap_points, color=_WHITE, colors=gap_colors)
        return fm.SceneUpdate(entities=[
            self._entity(f"{frame}/leader", stamp, "road", locked=True, **self._road(len(front_x))),
            self._entity(frame, stamp, "platoon", cubes=cubes, texts=texts),
            self._entity(frame, stamp, "gaps", lines=[gaps]),
            self._entity(frame, stamp, "links", lines=links),
        ])
