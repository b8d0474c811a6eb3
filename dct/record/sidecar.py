"""The 3D scene of a run recorded without one, drawn from its logged steps into a sidecar MCAP.

A finished log is never rewritten, so the scene goes to `<run>/scene.mcap` beside it: Foxglove opens
both files together (select both in *Open local file*) and plays them on one clock, since the scene
keeps the log times of the steps it draws.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from dct.core.errors import InputError
from dct.core.version import __version__
from dct.record.reader import iter_messages, log_segments, read_log
from dct.record.scene import ENCODING, SCENE_TOPIC, ScenePainter, published_schema
from dct.record.writer import partial_path

SIDECAR = "scene.mcap"
_TOPICS = ("/platoon/state", "/comm/drop", "/comm/adjacency")


def _step_inputs(state: dict, drop: dict, adjacency: dict) -> tuple[np.ndarray, ...]:
    """The logged messages of one env step as ScenePainter.env_messages takes them."""
    position = np.asarray(state["position_m"], dtype=np.float64)
    error = np.where(state["has_predecessor"], np.asarray(state["spacing_error_m"], dtype=np.float64), np.nan)
    # logged rows are per receiver, indexed by sender; the painter takes [sender, receiver]
    used = np.array([row["adjacency"] for row in adjacency["rows"]], dtype=bool).T
    lost = np.array([row["dropped"] for row in drop["rows"]], dtype=bool).T
    return position, error, used, lost


def check_drawable(run_dir: Path) -> list[Path]:
    """The run's log segments, when a sidecar scene can be drawn for it; InputError when the sidecar
    exists already, the run has no log, or its log holds a scene of its own."""
    run_dir = Path(run_dir)
    out = run_dir / SIDECAR
    if out.exists():
        raise InputError(f"{out} already exists; a finished log is never overwritten (delete it to redraw)")
    segments = log_segments(run_dir)
    if not segments:
        raise InputError(f"no log.mcap in {run_dir}")
    # topics=(): channels and schemas only, no message decoded
    if any(SCENE_TOPIC.format(0) in read_log(seg, ()).schema_names for seg in segments[:1]):
        raise InputError(f"{run_dir.name}: its log records the 3D scene already (/scene/env0)")
    return segments


def write_scene_sidecar(
    run_dir: Path, painter: ScenePainter, advance: Callable[[int], None] | None = None
) -> tuple[Path, int]:
    """Draw every logged step of the painter's envs (`painter.envs`) into run_dir/scene.mcap; (its path,
    env steps drawn). Raises InputError as check_drawable does, or when the log holds no step of them."""
    run_dir = Path(run_dir)
    segments = check_drawable(run_dir)
    out = run_dir / SIDECAR
    partial = partial_path(out)
    try:
        handle = open(partial, "xb")  # noqa: SIM115 (closed below)
    except FileExistsError:
        raise InputError(f"{partial} already exists (another `dct scene`, or a crashed one)") from None
    except OSError as exc:
        raise InputError(f"cannot create {partial}: {exc.strerror}") from None
    steps = 0
    try:
        with handle:
            writer = Writer(handle, compression=CompressionType.ZSTD)
            writer.start(profile="", library=f"dct/{__version__}")
            schema_ids: dict[str, int] = {}
            channels: dict[str, int] = {}
            pending: dict[int, dict[str, dict]] = {}  # env -> topic -> message of the step being gathered
            for segment in segments:
                for topic, log_ns, msg in iter_messages(segment, _TOPICS):
                    if not painter.draws(msg["env"]):
                        continue
                    gathered = pending.setdefault(msg["env"], {})
                    gathered[topic] = msg
                    if topic != "/comm/adjacency":  # the last of an env step's messages
                        continue
                    del pending[msg["env"]]
                    if "/platoon/state" not in gathered or "/comm/drop" not in gathered:
                        continue  # a step cut in half by a damaged chunk
                    inputs = _step_inputs(gathered["/platoon/state"], gathered["/comm/drop"], msg)
                    for scene_topic, name, data in painter.env_messages(msg["env"], *inputs, log_ns):
                        if scene_topic not in channels:
                            if name not in schema_ids:
                                schema = published_schema(name)
                                schema_ids[name] = writer.register_schema(
                                    name=schema.name, encoding=schema.encoding, data=bytes(schema.data))
                            channels[scene_topic] = writer.register_channel(
                                topic=scene_topic, message_encoding=ENCODING, schema_id=schema_ids[name])
                        writer.add_message(channels[scene_topic], log_ns, data, log_ns)
                    steps += 1
                    if advance is not None:
                        advance(1)
            writer.finish()
        if steps == 0:
            envs = ", ".join(str(e) for e in painter.envs)
            raise InputError(f"{run_dir.name}: its log holds no steps of env {envs} to draw "
                             "(record.every_step was off, or the run has no such env?)")
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    return out, steps
