"""The optimisation loop every network's training shares: steps, log windows, evaluations and checkpoints.

Each trainer says what one step is (``take_step``: its batch, losses and update, returning the loss terms)
and how its run is saved (``save``); the loop counts steps from where a resumed run stopped, averages the
terms over each log window, times the steps (evaluations left out) and checkpoints on schedule.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from training.common import resume_training, save_training


@dataclass(frozen=True)
class LoopPlan:
    steps: int
    log_every: int
    checkpoint_every: int
    eval_every: int = 0  # 0: no evaluation during the run
    stop_at: int | None = None  # checkpoint and stop here, as an interrupted run would (tests resume from it)


@dataclass
class LoopState:
    step: int = 0
    elapsed: float = 0.0  # seconds spent in steps, over every session of a resumed run


def update(optimiser: torch.optim.Optimizer, loss: torch.Tensor, schedule=None) -> None:
    """One gradient step on ``loss`` (and one of the learning-rate schedule, when given)."""
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    optimiser.step()
    if schedule is not None:
        schedule.step()


def run_loop(
    state: LoopState,
    plan: LoopPlan,
    take_step: Callable[[int], dict[str, float]],
    *,
    emit: Callable[[dict], None],
    save: Callable[[], None],
    evaluate: Callable[[], dict] | None = None,
) -> bool:
    """Step from ``state.step`` to ``plan.steps``; True when the run is finished, False when it stopped at
    ``plan.stop_at``. ``take_step(step)`` trains one step and returns its terms (a ``loss`` among them);
    every ``log_every`` steps their means over the window go to ``emit`` with the step rate. ``save()``
    runs every ``checkpoint_every`` steps, at the end and at ``stop_at``."""
    window: dict[str, list[float]] = {}
    window_start, window_steps = time.perf_counter(), 0
    while state.step < plan.steps:
        started = time.perf_counter()
        terms = take_step(state.step)
        if not math.isfinite(terms["loss"]):
            raise FloatingPointError(f"non-finite loss at step {state.step}: {terms}")
        state.step += 1
        state.elapsed += time.perf_counter() - started
        window_steps += 1
        for key, value in terms.items():
            window.setdefault(key, []).append(float(value))
        if state.step % plan.log_every == 0 or state.step == plan.steps:
            now = time.perf_counter()
            emit(
                {
                    "step": state.step,
                    **{key: float(np.mean(values)) for key, values in window.items()},
                    "steps_per_s": window_steps / max(now - window_start, 1e-9),
                    "elapsed_s": round(state.elapsed, 1),
                }
            )
            window, window_start, window_steps = {}, now, 0
        if evaluate and plan.eval_every and state.step % plan.eval_every == 0 and state.step < plan.steps:
            emit({"event": "eval", "step": state.step, **evaluate()})
            window_start = time.perf_counter()  # keep the evaluation out of the step rate
        if state.step % plan.checkpoint_every == 0 or state.step in (plan.steps, plan.stop_at):
            save()
        if state.step == plan.stop_at:
            return False
    return True


def run_scheduled(
    model: torch.nn.Module,
    optimiser: torch.optim.Optimizer,
    schedule,
    checkpoint: Path,
    plan: LoopPlan,
    batch_loss: Callable[[int], torch.Tensor],
    *,
    emit: Callable[[dict], None],
) -> int | None:
    """``run_loop`` for a trainer whose state is its model, optimiser and schedule, resumed from ``checkpoint``
    when it exists: ``batch_loss(step)`` is the step's loss. Returns the steps done, None at ``plan.stop_at``."""
    state = LoopState(step=resume_training(checkpoint, model, optimiser, schedule))

    def take_step(step: int) -> dict[str, float]:
        model.train()
        loss = batch_loss(step)
        update(optimiser, loss, schedule)
        return {"loss": loss.item()}

    save = lambda: save_training(checkpoint, model, optimiser, schedule, state.step)
    return state.step if run_loop(state, plan, take_step, emit=emit, save=save) else None
