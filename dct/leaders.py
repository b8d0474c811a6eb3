"""Leader speed profiles: bundled NGSIM I-80 CSVs, CSV / raw NGSIM loaders, synthetic stop-and-go, windows."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from dct.errors import LeaderProfileError
from dct.recipe import LeaderConfig, SyntheticLeaderConfig
from dct.splits import bundled_file, bundled_split, split_profiles

FT_TO_M = 0.3048
NGSIM_FRAME_S = 0.1


@dataclass(frozen=True)
class LeaderProfile:
    """A leader speed trace on the control grid (dt_s); accel is the derivative the leader rides with."""

    name: str
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    dt_s: float

    @property
    def steps(self) -> int:
        return len(self.speed_mps)

    def window(self, window_steps: int, offset: int) -> tuple[np.ndarray, np.ndarray]:
        """Speeds and accelerations of steps 0..window_steps (window_steps + 1 samples) from `offset`."""
        end = offset + window_steps + 1
        if offset < 0 or end > self.steps:
            raise LeaderProfileError(
                f"profile {self.name} has {self.steps} samples; a window of {window_steps} steps "
                f"from offset {offset} needs {end}"
            )
        return self.speed_mps[offset:end], self.accel_mps2[offset:end]

    def max_offset(self, window_steps: int) -> int:
        return self.steps - window_steps - 1

    def travel_m(self, window_steps: int, offset: int = 0) -> float:
        """Distance the leader covers over a window (what the road must hold)."""
        speed, _ = self.window(window_steps, offset)
        return float(np.sum(speed[1:]) * self.dt_s)


def bundled_profiles() -> list[str]:
    """Names of the NGSIM I-80 training profiles shipped with the package (the test split: dct.splits)."""
    return list(split_profiles("train"))


def bundled_readme() -> str:
    return (resources.files("dct.data") / "ngsim" / "README.md").read_text()


def _resample(name: str, t_s: np.ndarray, speed: np.ndarray, accel: np.ndarray | None, dt_s: float):
    if len(t_s) < 2 or np.any(np.diff(t_s) <= 0):
        raise LeaderProfileError(f"{name}: time column must increase strictly and hold 2+ rows")
    grid = np.arange(t_s[0], t_s[-1] + 1e-9, dt_s)
    speed_g = np.interp(grid, t_s, speed)
    accel_g = np.gradient(speed_g, dt_s) if accel is None else np.interp(grid, t_s, accel)
    if np.any(~np.isfinite(speed_g)) or np.any(speed_g < 0):
        raise LeaderProfileError(f"{name}: speeds must be finite and non-negative")
    return LeaderProfile(name=name, speed_mps=speed_g, accel_mps2=accel_g, dt_s=dt_s)


def load_csv(path: str | Path, dt_s: float = 0.1, name: str | None = None) -> LeaderProfile:
    """A `t_s,speed_mps[,accel_mps2]` CSV, resampled onto the dt_s grid (accel derived when absent)."""
    p = Path(path)
    if not p.is_file():
        raise LeaderProfileError(f"leader profile not found: {p}")
    with p.open(newline="") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        if "t_s" not in cols or "speed_mps" not in cols:
            if "Vehicle_ID" in cols:
                raise LeaderProfileError(f"{p} is a raw NGSIM file: set leader.ngsim_vehicle_id")
            raise LeaderProfileError(f"{p}: expected columns t_s,speed_mps[,accel_mps2], got {cols}")
        try:
            rows = [(float(r["t_s"]), float(r["speed_mps"]), r.get("accel_mps2")) for r in reader]
        except (TypeError, ValueError) as exc:
            raise LeaderProfileError(f"{p}: non-numeric value ({exc})") from None
    t = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    has_acc = "accel_mps2" in cols and all(r[2] not in (None, "") for r in rows)
    a = np.array([float(r[2]) for r in rows]) if has_acc else None
    return _resample(name or p.stem, t, v, a, dt_s)


def load_ngsim_raw(path: str | Path, vehicle_id: int, dt_s: float = 0.1) -> LeaderProfile:
    """One vehicle from a raw NGSIM trajectory file (Vehicle_ID, Frame_ID, ..., v_Vel ft/s, v_Acc ft/s^2)."""
    p = Path(path)
    if not p.is_file():
        raise LeaderProfileError(f"NGSIM file not found: {p}")
    frames, speeds, accels = [], [], []
    with p.open(newline="") as fh:
        reader = csv.DictReader(fh)
        need = {"Vehicle_ID", "Frame_ID", "v_Vel", "v_Acc"}
        if not need <= set(reader.fieldnames or []):
            raise LeaderProfileError(f"{p}: raw NGSIM needs columns {sorted(need)}")
        for row in reader:
            if int(float(row["Vehicle_ID"])) != vehicle_id:
                continue
            frames.append(int(float(row["Frame_ID"])))
            speeds.append(float(row["v_Vel"]) * FT_TO_M)
            accels.append(float(row["v_Acc"]) * FT_TO_M)
    if not frames:
        raise LeaderProfileError(f"{p}: no rows for Vehicle_ID {vehicle_id}")
    order = np.argsort(frames)
    f = np.asarray(frames)[order]
    t = (f - f[0]) * NGSIM_FRAME_S
    return _resample(f"{p.stem}_veh{vehicle_id}", t, np.asarray(speeds)[order], np.asarray(accels)[order], dt_s)


def synthetic_profiles(cfg: SyntheticLeaderConfig, seed: int, dt_s: float = 0.1) -> list[LeaderProfile]:
    """Seeded stop-and-go traces: a sum of two random waves around a mean, acceleration-limited, speed >= 0."""
    gen = np.random.default_rng(seed)
    steps = int(round(cfg.duration_s / dt_s)) + 1
    t = np.arange(steps) * dt_s
    out = []
    for k in range(cfg.count):
        lo, hi = cfg.wave_period_s
        periods = gen.uniform(lo, hi, size=2)
        phases = gen.uniform(0, 2 * np.pi, size=2)
        amps = cfg.wave_amplitude_mps * gen.uniform(0.4, 1.0, size=2)
        target = cfg.mean_speed_mps + sum(
            a * np.sin(2 * np.pi * t / T + ph) for a, T, ph in zip(amps, periods, phases, strict=True)
        )
        target = np.clip(target, 0.0, None)
        # integrate towards the target with bounded acceleration so the leader is physically drivable
        speed = np.empty(steps)
        speed[0] = target[0]
        max_dv = cfg.accel_limit_mps2 * dt_s
        for n in range(1, steps):
            speed[n] = max(0.0, speed[n - 1] + np.clip(target[n] - speed[n - 1], -max_dv, max_dv))
        accel = np.gradient(speed, dt_s)
        out.append(LeaderProfile(f"synthetic-{seed}-{k}", speed, accel, dt_s))
    return out


def resolve_profile(ref: str, cfg: LeaderConfig, dt_s: float) -> LeaderProfile:
    """A bundled name, a `t_s,speed_mps` CSV path, or a raw NGSIM file (with cfg.ngsim_vehicle_id)."""
    if bundled_split(ref) is not None:
        with resources.as_file(bundled_file(ref)) as real:
            return load_csv(real, dt_s, name=ref)
    p = Path(ref)
    if not p.exists():
        raise LeaderProfileError(
            f"leader profile {ref!r} is neither a bundled profile ({', '.join(bundled_profiles())}) nor a file"
        )
    if cfg.ngsim_vehicle_id is not None:
        return load_ngsim_raw(p, cfg.ngsim_vehicle_id, dt_s)
    return load_csv(p, dt_s)


def training_profiles(cfg: LeaderConfig, dt_s: float, seed: int) -> list[LeaderProfile]:
    """The pool training episodes draw their leader windows from."""
    pool: list[LeaderProfile] = []
    if cfg.source in ("ngsim", "csv", "mixed"):
        pool += [resolve_profile(ref, cfg, dt_s) for ref in cfg.profiles]
    if cfg.source in ("synthetic", "mixed"):
        pool += synthetic_profiles(cfg.synthetic, seed, dt_s)
    short = [p.name for p in pool if p.max_offset(cfg.window_steps) < 0]
    if short:
        raise LeaderProfileError(f"profiles shorter than window_steps={cfg.window_steps}: {', '.join(short)}")
    return pool
