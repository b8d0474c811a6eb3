"""Leader speed profiles: bundled NGSIM I-80 CSVs, CSV / raw NGSIM loaders, synthetic stop-and-go, windows."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from dct.core.errors import LeaderProfileError
from dct.core.recipe import LeaderConfig, SyntheticLeaderConfig
from dct.core.textfile import read_text
from dct.data.splits import bundled_file, bundled_split, split_profiles

FT_TO_M = 0.3048
NGSIM_FRAME_S = 0.1
# the recipe's own limits (platoon.speed_max_mps, platoon.accel_*_mps2): beyond them the numbers are not a car
MAX_LEADER_SPEED_MPS = 200.0
MAX_LEADER_ACCEL_MPS2 = 100.0
MAX_PROFILE_STEPS = 1_000_000  # samples on the control grid (28 h at 0.1 s); more is a wrong time column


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
    """Names of the NGSIM I-80 training profiles shipped with the package (the test split: dct.data.splits)."""
    return list(split_profiles("train"))


def bundled_readme() -> str:
    return (resources.files("dct.data") / "ngsim" / "README.md").read_text()


def _resample(name: str, t_s: np.ndarray, speed: np.ndarray, accel: np.ndarray | None, dt_s: float):
    for column, values in (("t_s", t_s), ("speed_mps", speed), ("accel_mps2", accel)):
        if values is not None and not np.all(np.isfinite(values)):
            raise LeaderProfileError(f"{name}: {column} holds a value that is not finite (nan or inf)")
    if len(t_s) < 2 or np.any(np.diff(t_s) <= 0):
        raise LeaderProfileError(f"{name}: time column must increase strictly and hold 2+ rows")
    for column, values, limit, unit in (("speed_mps", speed, MAX_LEADER_SPEED_MPS, "m/s"),
                                        ("accel_mps2", accel, MAX_LEADER_ACCEL_MPS2, "m/s^2")):
        if values is not None and np.any(np.abs(values) > limit):
            k = int(np.argmax(np.abs(values) > limit))
            raise LeaderProfileError(f"{name}: {column} is {values[k]:.4g} {unit} at t_s = {t_s[k]:.4g}; "
                                     f"a leader profile stays within +-{limit:g} {unit}")
    if (t_s[-1] - t_s[0]) / dt_s > MAX_PROFILE_STEPS:
        raise LeaderProfileError(
            f"{name}: {t_s[-1] - t_s[0]:.4g} s long; a leader profile is at most {MAX_PROFILE_STEPS * dt_s:.0f} s"
        )
    grid = np.arange(t_s[0], t_s[-1] + 1e-9, dt_s)
    speed_g = np.interp(grid, t_s, speed)
    accel_g = np.gradient(speed_g, dt_s) if accel is None else np.interp(grid, t_s, accel)
    if np.any(~np.isfinite(speed_g)) or np.any(speed_g < 0):
        raise LeaderProfileError(f"{name}: speeds must be finite and non-negative")
    return LeaderProfile(name=name, speed_mps=speed_g, accel_mps2=accel_g, dt_s=dt_s)


def _profile_rows(reader, cols: list[str]) -> list[tuple[float, float, str | None]]:
    """(t_s, speed_mps, the accel_mps2 text or None) of each row, read as csv.DictReader reads them (a
    repeated column's last value, blank lines skipped, a short row's missing cells None) at a fraction
    of its cost: plain rows, no dict per row."""
    last = {name: k for k, name in enumerate(cols)}
    it, iv, ia, width = last["t_s"], last["speed_mps"], last.get("accel_mps2"), len(cols)
    rows = []
    for row in reader:
        if not row:
            continue
        if len(row) < width:
            row = row + [None] * (width - len(row))
        rows.append((float(row[it]), float(row[iv]), None if ia is None else row[ia]))
    return rows


def load_csv(path: str | Path, dt_s: float = 0.1, name: str | None = None) -> LeaderProfile:
    """A `t_s,speed_mps[,accel_mps2]` CSV, resampled onto the dt_s grid (accel derived when absent)."""
    p = Path(path)
    if not p.is_file():
        raise LeaderProfileError(f"leader profile not found: {p}")
    reader = csv.reader(io.StringIO(read_text(p, "leader profile", error=LeaderProfileError), newline=""))
    try:
        cols = next(reader, None) or []
        if "t_s" not in cols or "speed_mps" not in cols:
            if "Vehicle_ID" in cols:
                raise LeaderProfileError(f"{p} is a raw NGSIM file: set leader.ngsim_vehicle_id")
            raise LeaderProfileError(f"{p}: expected columns t_s,speed_mps[,accel_mps2], got {cols}")
        rows = _profile_rows(reader, cols)
        has_acc = "accel_mps2" in cols and all(r[2] not in (None, "") for r in rows)
        a = np.array([float(r[2]) for r in rows]) if has_acc else None
    except (TypeError, ValueError, csv.Error) as exc:
        raise LeaderProfileError(f"{p}: non-numeric value or malformed row ({exc})") from None
    t = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    return _resample(name or p.stem, t, v, a, dt_s)


def load_ngsim_raw(path: str | Path, vehicle_id: int, dt_s: float = 0.1) -> LeaderProfile:
    """One vehicle from a raw NGSIM trajectory file (Vehicle_ID, Frame_ID, ..., v_Vel ft/s, v_Acc ft/s^2)."""
    p = Path(path)
    if not p.is_file():
        raise LeaderProfileError(f"NGSIM file not found: {p}")
    frames, speeds, accels = [], [], []
    reader = csv.DictReader(io.StringIO(read_text(p, "NGSIM file", error=LeaderProfileError), newline=""))
    try:
        need = {"Vehicle_ID", "Frame_ID", "v_Vel", "v_Acc"}
        if not need <= set(reader.fieldnames or []):
            raise LeaderProfileError(f"{p}: raw NGSIM needs columns {sorted(need)}")
        for row in reader:
            if int(float(row["Vehicle_ID"])) != vehicle_id:
                continue
            frames.append(int(float(row["Frame_ID"])))
            speeds.append(float(row["v_Vel"]) * FT_TO_M)
            accels.append(float(row["v_Acc"]) * FT_TO_M)
    except (TypeError, ValueError, OverflowError, csv.Error) as exc:
        raise LeaderProfileError(f"{p}: non-numeric value or malformed row ({exc})") from None
    if not frames:
        raise LeaderProfileError(f"{p}: no rows for Vehicle_ID {vehicle_id}")
    order = np.argsort(frames)
    f = np.asarray(frames)[order]
    t = (f - f[0]) * NGSIM_FRAME_S
    return _resample(f"{p.stem}_veh{vehicle_id}", t, np.asarray(speeds)[order], np.asarray(accels)[order], dt_s)


def synthetic_profiles(cfg: SyntheticLeaderConfig, seed: int, dt_s: float = 0.1) -> list[LeaderProfile]:
    """Seeded stop-and-go traces: a sum of two random waves around a mean, optional hard brakes, acceleration-
    limited, speed >= 0."""
    gen = np.random.default_rng(seed)
    steps = int(round(cfg.duration_s / dt_s)) + 1
    t = np.arange(steps) * dt_s
    max_up = cfg.accel_limit_mps2 * dt_s
    max_down = (cfg.brake_limit_mps2 or cfg.accel_limit_mps2) * dt_s
    out = []
    for k in range(cfg.count):
        lo, hi = cfg.wave_period_s
        periods = gen.uniform(lo, hi, size=2)
        phases = gen.uniform(0, 2 * np.pi, size=2)
        amps = cfg.wave_amplitude_mps * gen.uniform(0.4, 1.0, size=2)
        # the draws below exist only when their options are on, so default profiles stay what they were
        mean = cfg.mean_speed_mps if cfg.mean_speed_range_mps is None else gen.uniform(*cfg.mean_speed_range_mps)
        target = mean + sum(a * np.sin(2 * np.pi * t / T + ph) for a, T, ph in zip(amps, periods, phases, strict=True))
        if cfg.brakes_per_minute > 0:
            target = _with_brakes(target, t, gen, cfg.brakes_per_minute * cfg.duration_s / 60.0)
        target = np.clip(target, 0.0, None)
        # integrate towards the target with bounded acceleration so the leader is physically drivable
        speed = np.empty(steps)
        speed[0] = target[0]
        for n in range(1, steps):
            speed[n] = max(0.0, speed[n - 1] + np.clip(target[n] - speed[n - 1], -max_down, max_up))
        accel = np.gradient(speed, dt_s)
        out.append(LeaderProfile(f"synthetic-{seed}-{k}", speed, accel, dt_s))
    return out


def _with_brakes(target: np.ndarray, t: np.ndarray, gen: np.random.Generator, expected: float) -> np.ndarray:
    """Target speeds with Poisson-many hard brakes: from a uniform time, hold 0-70 % of the speed for 3-10 s."""
    out = target.copy()
    for _ in range(gen.poisson(expected)):
        start_s, hold_s, keep = gen.uniform(0, t[-1]), gen.uniform(3.0, 10.0), gen.uniform(0.0, 0.7)
        inside = (t >= start_s) & (t < start_s + hold_s)
        out[inside] = np.minimum(out[inside], keep * target[inside])
    return out


# --------------------------------------------------------------------------- stress leaders
STRESS_DURATION_S = 60.0
STRESS_BRAKE_MPS2 = -3.0  # the physical limit of the recipes (platoon.accel_min_mps2)


def _from_accel(name: str, v0_mps: float, accel_of_t, dt_s: float, v_min_mps: float = 0.0) -> LeaderProfile:
    """Integrate a commanded acceleration a(t, v) on the dt grid (speed floored at v_min): v_{k+1} = v_k + dt a_k,
    with accel_k the acceleration that actually takes v_k to v_{k+1}, as the CAV model applies it."""
    steps = int(round(STRESS_DURATION_S / dt_s)) + 1
    speed = np.empty(steps)
    speed[0] = v0_mps
    for k in range(steps - 1):
        speed[k + 1] = max(v_min_mps, speed[k] + dt_s * accel_of_t(k * dt_s, speed[k]))
    accel = np.append(np.diff(speed) / dt_s, 0.0)
    return LeaderProfile(name, speed, accel, dt_s)


def _emergency_brake(v_from: float, v_to: float, at_s: float = 15.0):
    """Cruise at v_from, brake at the limit from at_s until v_to, hold v_to."""
    return lambda t, v: STRESS_BRAKE_MPS2 if t >= at_s and v > v_to + 1e-9 else 0.0


def _stop_and_go(t: float, v: float) -> float:
    """From standstill: +2 m/s^2 to 12 m/s, cruise, brake at the limit to 0, wait; a 20 s cycle."""
    phase = t % 20.0
    if phase < 6.0:
        return 2.0 if v < 12.0 else 0.0
    if phase < 10.0:
        return 0.0
    return STRESS_BRAKE_MPS2 if phase < 15.0 else 0.0


def _highway_waves(t: float, v: float) -> float:
    """Speed waves 22-30 m/s (period 12 s) tracked with accelerations up to the limits."""
    target = 26.0 + 4.0 * np.sin(2 * np.pi * t / 12.0)
    return float(np.clip((target - v) / 0.5, STRESS_BRAKE_MPS2, 3.0))


STRESS_LEADERS = {
    "stress-brake-20-0": (20.0, _emergency_brake(20.0, 0.0), 0.0),
    "stress-brake-20-2": (20.0, _emergency_brake(20.0, 2.0), 2.0),
    "stress-brake-30-0": (30.0, _emergency_brake(30.0, 0.0), 0.0),
    "stress-stop-go": (0.0, _stop_and_go, 0.0),
    "stress-highway-waves": (26.0, _highway_waves, 0.0),
}


def stress_profile(name: str, dt_s: float) -> LeaderProfile:
    """A named out-of-range leader (STRESS_LEADERS): emergency brakes at -3 m/s^2, stop-and-go from 0, waves."""
    if name not in STRESS_LEADERS:
        raise LeaderProfileError(f"unknown stress leader {name!r} ({', '.join(STRESS_LEADERS)})")
    v0, accel_of_t, v_min = STRESS_LEADERS[name]
    return _from_accel(name, v0, accel_of_t, dt_s, v_min)


def resolve_profile(ref: str, cfg: LeaderConfig, dt_s: float) -> LeaderProfile:
    """A bundled (training or test split) or stress-leader name, a `t_s,speed_mps` CSV path, or a raw NGSIM
    file (cfg.ngsim_vehicle_id)."""
    if ref in STRESS_LEADERS:
        return stress_profile(ref, dt_s)
    if bundled_split(ref) is not None:
        with resources.as_file(bundled_file(ref)) as real:
            return load_csv(real, dt_s, name=ref)
    p = Path(ref)
    if not p.exists():
        raise LeaderProfileError(
            f"leader profile {ref!r} is neither a bundled profile ({', '.join(bundled_profiles())}), "
            f"a stress leader ({', '.join(STRESS_LEADERS)}) nor a file"
        )
    if cfg.ngsim_vehicle_id is not None:
        return load_ngsim_raw(p, cfg.ngsim_vehicle_id, dt_s)
    return load_csv(p, dt_s)


def draw_weights(cfg: LeaderConfig, pool: list[LeaderProfile]) -> np.ndarray | None:
    """The chance of each profile of the training pool (None: uniform), from leader.synthetic.share.

    The pool is training_profiles' order: the recorded profiles, then leader.synthetic.count synthetic ones."""
    share = cfg.synthetic.share
    if share is None or cfg.source != "mixed":
        return None
    n_syn = cfg.synthetic.count
    n_rec = len(pool) - n_syn
    return np.array([(1 - share) / n_rec] * n_rec + [share / n_syn] * n_syn)


def draw_profile(pool: list[LeaderProfile], weights: np.ndarray | None, rng: np.random.Generator) -> LeaderProfile:
    """One profile of the pool; uniform draws keep the stream of recipes written before weights existed."""
    if weights is None:
        return pool[int(rng.integers(len(pool)))]
    return pool[int(rng.choice(len(pool), p=weights))]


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
