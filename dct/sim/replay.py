"""A run's logged episodes -> the files SUMO needs to replay them (net, vTypes, FCD, config), any backend."""

from __future__ import annotations

import os
import shutil
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dct.analysis.episodes import EpisodeTrace
from dct.core.errors import DctError, SimCrashed
from dct.sim.sumo_net import PLATOON_CLASS, PLATOON_TYPE, RoadLayout, TrafficSpec, build_network, sumo_binary

CONFIG_FILE = "replay.sumocfg"
NET_FILE = "replay.net.xml"
TYPES_FILE = "replay.rou.xml"
FCD_FILE = "replay.fcd.xml"
VIEW_FILE = "replay.view.xml"
LEADER_TYPE = "leader"
ROAD_MARGIN_M = 50.0  # road beyond the farthest logged position, so no vehicle reaches the end
HEADING_EAST_DEG = 90.0  # SUMO angles: 0 = north, clockwise; every road runs along +x


class ReplayError(DctError):
    """The replay asked for cannot be made (no such episode, no display for sumo-gui)."""

    exit_code = 2


class NoDisplay(ReplayError):
    """sumo-gui was asked for where no graphical display is available."""


@dataclass(frozen=True)
class ReplayRoad:
    """Which logged episode one SUMO road replays."""

    road: int
    env: int
    episode: int
    profile: str | None
    steps: int


@dataclass(frozen=True)
class ReplayFiles:
    folder: Path
    config: Path
    net: Path
    types: Path
    fcd: Path
    view: Path
    roads: list[ReplayRoad]
    end_s: float


def vehicle_id(road: int, vehicle: int) -> str:
    """p<road>.<index>, as the SUMO backend names platoon vehicles (0 = leader)."""
    return f"p{road}.{vehicle}"


def lane_starts(net_path: Path, lane_ids: Sequence[str]) -> dict[str, tuple[float, float]]:
    """(x, y) of the first shape point of each lane in a SUMO net file (lane position 0)."""
    wanted, out = set(lane_ids), {}
    for lane in ET.parse(net_path).getroot().iter("lane"):
        lane_id = lane.get("id")
        if lane_id in wanted:
            x, y = lane.get("shape", "").split()[0].split(",")
            out[lane_id] = (float(x), float(y))
    missing = wanted - set(out)
    if missing:
        raise SimCrashed(f"lanes {sorted(missing)[:3]} missing from {net_path}")
    return out


def fcd_xml(traces: Sequence[EpisodeTrace], lanes: Sequence[str], origins: Sequence[tuple[float, float]]) -> str:
    """SUMO floating-car data of episode k on lane lanes[k] (starting at origins[k]), all from time 0.

    The env's x (front bumper, along the road) is the lane position, so x_sumo = origin_x + x.
    """
    times = np.unique(np.concatenate([tr.t_s for tr in traces])) if traces else np.zeros(0)
    rows_at: dict[float, list[str]] = {round(float(t), 6): [] for t in times}
    for k, tr in enumerate(traces):
        x0, y0 = origins[k]
        for t, pos, speed in zip(tr.t_s.tolist(), tr.position_m.tolist(), tr.speed_mps.tolist(), strict=True):
            rows = rows_at[round(t, 6)]
            for i, (p, v) in enumerate(zip(pos, speed, strict=True)):
                kind = LEADER_TYPE if i == 0 else PLATOON_TYPE
                rows.append(
                    f'    <vehicle id="{vehicle_id(k, i)}" x="{x0 + p:.3f}" y="{y0:.3f}" '
                    f'angle="{HEADING_EAST_DEG:.2f}" type="{kind}" speed="{max(v, 0.0):.3f}" pos="{p:.3f}" '
                    f'lane="{lanes[k]}"/>'
                )
    out = ['<?xml version="1.0" encoding="UTF-8"?>', "<fcd-export>"]
    for t, rows in rows_at.items():
        out.append(f'  <timestep time="{t:.3f}">')
        out.extend(rows)
        out.append("  </timestep>")
    out.append("</fcd-export>")
    return "\n".join(out) + "\n"


def types_xml(length_m: float, max_speed_mps: float, dt_s: float) -> str:
    """The leader and CAV vTypes (platoon lane class, so the platoon lane admits them).

    tau = dt: SUMO's insertion check wants a gap of about speed * tau; with its default 1 s, followers at
    a short logged gap would enter a step late. The replay positions every vehicle, so the huge decel
    limits only keep SUMO from warning about "emergency braking" it does not do.
    """
    common = (f'vClass="{PLATOON_CLASS}" length="{length_m:.6f}" minGap="0.001" maxSpeed="{max_speed_mps:.3f}" '
              f'tau="{dt_s:.6f}" accel="10000" decel="10000" emergencyDecel="10000" sigma="0" speedDev="0"')
    return (
        "<routes>\n"
        f'  <vType id="{LEADER_TYPE}" {common} color="220,60,40"/>\n'
        f'  <vType id="{PLATOON_TYPE}" {common} color="40,110,220"/>\n'
        "</routes>\n"
    )


def config_xml(dt_s: float, end_s: float) -> str:
    """A sumocfg that replays replay.fcd.xml on replay.net.xml (paths relative to the config).

    The vTypes go in as an additional file: the replay device creates its vehicles before route files load.
    """
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<configuration>
  <input>
    <net-file value="{NET_FILE}"/>
    <additional-files value="{TYPES_FILE}"/>
  </input>
  <time>
    <begin value="0"/>
    <end value="{end_s:.3f}"/>
    <step-length value="{dt_s:.6f}"/>
  </time>
  <processing>
    <time-to-teleport value="-1"/>
    <collision.action value="warn"/>
  </processing>
  <fcd_replay_device>
    <device.fcd-replay.files value="{FCD_FILE}"/>
  </fcd_replay_device>
  <report>
    <no-step-log value="true"/>
  </report>
  <gui_only>
    <gui-settings-file value="{VIEW_FILE}"/>
  </gui_only>
</configuration>
"""


def view_xml(dt_s: float) -> str:
    """sumo-gui settings: real-time delay (one step per dt)."""
    return f'<viewsettings>\n  <scheme name="real world"/>\n  <delay value="{dt_s * 1000:.0f}"/>\n</viewsettings>\n'


def write_replay(traces: Sequence[EpisodeTrace], folder: str | Path, recipe=None,
                 cache_dir: str | Path | None = None) -> ReplayFiles:
    """Write the replay of `traces` (one road each, side by side, all starting at time 0) into `folder`.

    Step length, vehicle length, lane width and road length come from the run's `recipe` (when it can be
    read; else the step from the logged times and the recipe defaults); the road grows to the farthest
    logged position.
    """
    from dct.analysis.metrics import infer_dt_s
    from dct.core.recipe import Cv2xConfig, PlatoonConfig, SimConfig

    if not traces:
        raise ReplayError("no episodes to replay")
    platoon = PlatoonConfig() if recipe is None else recipe.platoon
    dt_s = infer_dt_s(traces[0]) if recipe is None else platoon.dt_s
    road_length_m = (SimConfig() if recipe is None else recipe.sim).road_length_m
    lane_width_m = (Cv2xConfig() if recipe is None else recipe.channel.cv2x).lane_width_m
    length_m = platoon.length_m
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    farthest_m = max(float(np.nanmax(tr.position_m)) for tr in traces if tr.n_steps)
    layout = RoadLayout(
        n_roads=len(traces), road_length_m=max(float(road_length_m), farthest_m + ROAD_MARGIN_M),
        lane_width_m=float(lane_width_m),
    )
    net = build_network(layout, TrafficSpec(vehicle_length_m=length_m), None if cache_dir is None else Path(cache_dir))
    files = ReplayFiles(
        folder=folder, config=folder / CONFIG_FILE, net=folder / NET_FILE, types=folder / TYPES_FILE,
        fcd=folder / FCD_FILE, view=folder / VIEW_FILE,
        roads=[ReplayRoad(k, tr.env, tr.episode, tr.profile, tr.n_steps) for k, tr in enumerate(traces)],
        end_s=max(float(tr.t_s[-1]) for tr in traces if tr.n_steps) + dt_s,
    )
    shutil.copyfile(net.net, files.net)
    lanes = [layout.platoon_lane_id(k) for k in range(len(traces))]
    starts = lane_starts(files.net, lanes)
    max_speed = max(float(np.nanmax(tr.speed_mps)) for tr in traces if tr.n_steps)
    files.types.write_text(types_xml(length_m, max(layout.speed_limit_mps, max_speed + 1.0), dt_s))
    files.fcd.write_text(fcd_xml(traces, lanes, [starts[lane] for lane in lanes]))
    files.config.write_text(config_xml(dt_s, files.end_s))
    files.view.write_text(view_xml(dt_s))
    return files


def sumo_env() -> dict[str, str]:
    """The environment for SUMO's binaries: SUMO_HOME set, so it finds its XML schemas."""
    from dct.sim.sumo_net import sumo_home

    return {**os.environ, "SUMO_HOME": str(sumo_home())}


def sumo_command(config: Path, gui: bool) -> list[str]:
    """The command that plays the replay `config`: sumo-gui (started at once, real-time view) or headless sumo."""
    if not gui:
        return [str(sumo_binary("sumo")), "-c", str(config)]
    return [str(sumo_binary("sumo-gui")), "-c", str(config), "--start", "true"]


def check_display() -> None:
    """Raise NoDisplay where sumo-gui could not open a window (Linux/BSD without X11 or Wayland)."""
    if sys.platform in ("darwin", "win32"):
        return
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay("--gui needs a display, and DISPLAY is not set (run sumo-gui -c <replay.sumocfg> "
                        "where there is a screen, or use X forwarding)")
