"""The shared optimisation loop: what a trainer relies on when it hands over its steps."""

import math

import pytest
import torch

from training.loop import LoopPlan, LoopState, run_loop, update


def _fit_a_line(plan: LoopPlan, state: LoopState, records: list, saves: list, evaluations: list | None = None):
    """w fitted to y = 3x by SGD, one step per call; the trainer's side of the loop."""
    torch.manual_seed(0)
    weight = torch.nn.Parameter(torch.zeros(1))
    optimiser = torch.optim.SGD([weight], lr=0.5)
    x = torch.linspace(-1, 1, 16)

    def take_step(step: int) -> dict[str, float]:
        loss = ((weight * x - 3 * x) ** 2).mean()
        update(optimiser, loss)
        return {"loss": loss.item(), "step_seen": float(step)}

    evaluate = (lambda: {"weight": weight.item()}) if evaluations is not None else None
    finished = run_loop(state, plan, take_step, emit=records.append, save=lambda: saves.append(state.step), evaluate=evaluate)
    return finished, weight.item()


def test_the_loop_trains_logs_window_means_and_checkpoints_on_schedule():
    records, saves = [], []
    state = LoopState()
    finished, weight = _fit_a_line(LoopPlan(steps=10, log_every=4, checkpoint_every=3), state, records, saves)
    assert finished and state.step == 10 and state.elapsed > 0
    assert abs(weight - 3.0) < 0.5  # the steps really were taken
    steps = [r["step"] for r in records if "event" not in r]
    assert steps == [4, 8, 10]  # every log_every steps and at the end
    # Each record averages its own window: steps 0-3, 4-7, then 8-9 (0-based, as take_step sees them).
    assert [r["step_seen"] for r in records] == [1.5, 5.5, 8.5]
    assert records[0]["loss"] > records[-1]["loss"] and all(r["steps_per_s"] > 0 for r in records)
    assert saves == [3, 6, 9, 10]


def test_an_interrupted_run_saves_where_it_stops_and_a_resumed_one_goes_on_from_there():
    records, saves = [], []
    state = LoopState()
    finished, _ = _fit_a_line(LoopPlan(steps=10, log_every=100, checkpoint_every=100, stop_at=4), state, records, saves)
    assert not finished and state.step == 4 and saves == [4]
    records.clear()
    finished, _ = _fit_a_line(LoopPlan(steps=10, log_every=100, checkpoint_every=100), state, records, saves)
    assert finished and saves == [4, 10]
    assert [r["step"] for r in records] == [10] and records[0]["step_seen"] == 6.5  # steps 4-9 only


def test_evaluations_come_on_their_schedule_and_a_diverging_loss_stops_the_run():
    records, saves, evaluations = [], [], []
    _fit_a_line(LoopPlan(steps=6, log_every=6, checkpoint_every=6, eval_every=2), LoopState(), records, saves, evaluations)
    assert [r["step"] for r in records if r.get("event") == "eval"] == [2, 4]  # not at the end: the trainer does that
    with pytest.raises(FloatingPointError, match="step 2"):
        run_loop(
            LoopState(), LoopPlan(steps=5, log_every=1, checkpoint_every=5),
            lambda step: {"loss": math.nan if step == 2 else 1.0}, emit=lambda r: None, save=lambda: None,
        )
