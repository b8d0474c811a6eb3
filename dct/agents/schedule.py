"""Learning-rate schedule: a linear decay over the learning phase, a pure function of the env step count."""

from __future__ import annotations


def lr_scale(env_steps: int, warmup_steps: int, total_steps: int, final_fraction: float | None) -> float:
    """Factor on every base learning rate: 1 until the warm-up ends, then linear to final_fraction at total_steps.

    A function of the step count alone, so a resumed run sets the same rate as one that never stopped.
    None keeps the rates constant (the paper)."""
    if final_fraction is None:
        return 1.0
    span = max(total_steps - warmup_steps, 1)
    progress = min(max((env_steps - warmup_steps) / span, 0.0), 1.0)
    return 1.0 - (1.0 - final_fraction) * progress
