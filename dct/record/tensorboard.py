"""TensorBoard event files from a run's log messages: written live beside training (TensorBoardTee) or afterwards by `dct export --tensorboard`; it sits with the recorder so the train loop may use it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dct.core.errors import DctError
from dct.record.messages import episode_metrics_lists

UPDATE_TOPIC = "/train/update"
EPISODE_TOPIC = "/train/episode"


class NotATrainingRun(DctError):
    """The run logged no training statistics."""

    exit_code = 2


def _finite(v) -> bool:
    return v is not None and np.isfinite(v)


def update_scalars(msg: dict) -> Iterator[tuple[str, float]]:
    """(tag, value) of one /train/update: losses/*, grad_norm/*, alpha, prior_accuracy, env_steps_per_s."""
    for k, v in msg.get("losses", {}).items():
        yield f"losses/{k}", v
    for k, v in msg.get("grad_norms", {}).items():
        yield f"grad_norm/{k}", v
    for k in ("alpha", "prior_accuracy", "env_steps_per_s"):
        if k in msg:
            yield f"train/{k}", msg[k]


def episode_scalars(msg: dict) -> Iterator[tuple[str, float]]:
    """(tag, value) of one /train/episode: mean return and per-agent returns, length, collisions, and each
    metric as its mean over the CAVs where defined."""
    returns = msg.get("returns") or []
    if returns:
        yield "episode/return_mean", float(np.mean(returns))
        for i, r in enumerate(returns):
            yield f"episode_return/cav_{i + 1}", r
    yield "episode/length_steps", msg.get("length_steps", 0)
    yield "episode/collisions", msg.get("collisions", 0)
    for name, values in episode_metrics_lists(msg).items():
        defined = [v for v in values if _finite(v)]
        if defined:
            yield f"metrics/{name}", float(np.mean(defined))


def tensorboard_scalars(messages: dict[str, list[tuple[int, dict]]]) -> list[tuple[str, float, int, float]]:
    """(tag, value, env step, wall time s) for every scalar of a run's training topics, steps = env steps."""
    out = []
    for topic, scalars in ((UPDATE_TOPIC, update_scalars), (EPISODE_TOPIC, episode_scalars)):
        for log_time_ns, msg in messages.get(topic, []):
            step = int(msg.get("env_steps", 0))
            out.extend((tag, float(v), step, log_time_ns / 1e9) for tag, v in scalars(msg) if _finite(v))
    return out


# the checkpoint evals' S_i sit in a folder of their own below the training scalars' (TensorBoard shows it as a
# run beside them): TensorBoard follows only the newest events file of a folder, so a second file beside the
# live training events would stop their curves
CHECKPOINT_EVALS_FOLDER = "checkpoint_evals"


def checkpoint_eval_scalars(rows: list[dict]) -> list[tuple[str, float, int]]:
    """(tag, value, env step) of a training run's checkpoint evals, from the rows of
    dct.analysis.checkpoint_curve.curve_rows: per set (train, test, stress) the mean S_i over every CAV
    (checkpoint_eval/s_i_<set>, the headline) and over CAV2 on (checkpoint_eval/s_i_from_cav2_<set>)."""
    out = []
    for row in rows:
        for name, summary in row["sets"].items():
            for key, tag in (("mean_s_i", f"checkpoint_eval/s_i_{name}"),
                             ("mean_s_i_from_cav2", f"checkpoint_eval/s_i_from_cav2_{name}")):  # fmt: skip
                if _finite(summary.get(key)):
                    out.append((tag, float(summary[key]), int(row["env_steps"])))
    return out


def _summary_writer(folder: Path, flush_secs: int = 120):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise DctError("--tensorboard needs the tensorboard package: pip install tensorboard") from None
    return SummaryWriter(log_dir=str(folder), flush_secs=flush_secs)


def _clear_events(folder: Path) -> None:
    for old in folder.glob("events.out.tfevents.*"):  # a rewrite replaces the curves, never doubles them
        old.unlink()


def write_checkpoint_evals(folder: str | Path, scalars: list[tuple[str, float, int]]) -> int:
    """The checkpoint evals' scalars (checkpoint_eval_scalars) as the one events file of
    folder/CHECKPOINT_EVALS_FOLDER, replacing what it held; returns how many were written."""
    target = Path(folder) / CHECKPOINT_EVALS_FOLDER
    _clear_events(target)
    if not scalars:
        return 0
    writer = _summary_writer(target)
    try:
        for tag, value, step in scalars:
            writer.add_scalar(tag, value, global_step=step)
    finally:
        writer.close()
    return len(scalars)


def write_tensorboard(run_dir: str | Path, out_dir: str | Path, run_name: str) -> tuple[Path, int]:
    """Event files of the run's training scalars under out_dir/run_name (TensorBoard's one-folder-per-run
    layout, so `tensorboard --logdir out_dir` compares several exported runs); returns (folder, scalars)."""
    from dct.record.reader import read_run_logs

    messages = read_run_logs(run_dir, topics=(UPDATE_TOPIC, EPISODE_TOPIC)).messages
    if not messages.get(UPDATE_TOPIC):
        raise NotATrainingRun(f"{Path(run_dir).name} logged no /train/update messages: not a training run")
    scalars = tensorboard_scalars(messages)
    folder = Path(out_dir) / run_name
    _clear_events(folder)
    writer = _summary_writer(folder)
    try:
        for tag, value, step, wall_s in scalars:
            writer.add_scalar(tag, value, global_step=step, walltime=wall_s)
    finally:
        writer.close()
    return folder, len(scalars)


TENSORBOARD_FOLDER = "tensorboard"  # runs/<id>/tensorboard: the live event files of a training run


class TensorBoardTee:
    """A recorder that also writes the training scalars to TensorBoard event files as they are logged:
    the tags of `dct export --tensorboard` (update_scalars, episode_scalars) at the same env steps, so
    the live and the exported views match. Everything else goes to the wrapped recorder unchanged."""

    def __init__(self, recorder, folder: str | Path):
        self.folder = Path(folder)
        self._writer = _summary_writer(self.folder, flush_secs=10)
        self._recorder = recorder

    def write(self, topic: str, msg: dict, log_time_ns: int) -> None:
        from dct.record.messages import episode_message, train_update_message

        self._recorder.write(topic, msg, log_time_ns)
        if topic == UPDATE_TOPIC:
            msg, scalars = train_update_message(msg), update_scalars
        elif topic == EPISODE_TOPIC:
            msg, scalars = episode_message(msg), episode_scalars
        else:
            return
        step = int(msg.get("env_steps", 0))
        for tag, value in scalars(msg):
            if _finite(value):
                self._writer.add_scalar(tag, float(value), global_step=step)

    def close(self) -> None:
        try:
            self._recorder.close()
        finally:
            self._writer.close()

    def __getattr__(self, name: str):
        return getattr(self._recorder, name)
