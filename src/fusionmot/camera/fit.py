"""The one training loop of the camera networks (the detector and the depth refiner).

:func:`fit` runs the epochs: optimiser steps over the batches the caller gives, a learning
rate schedule stepped once per batch, validation after every epoch, and three files in the
output folder:

* ``last.pt`` after every epoch: ``{"weights": <weights file content>, "optimizer",
  "scheduler", "epoch", "best", "step"}``, what ``resume`` continues from;
* ``best.pt`` (the weights file alone, the small file to ship) whenever the epoch's
  validation score is the best so far; a tie goes to the later epoch;
* ``report.json``: the last validation report.

Resume semantics (both networks): ``resume=True`` needs ``last.pt`` (a missing one is an
error, not a fresh start) and the same training config as recorded in it, compared field by
field as JSON; fields the config class gained since the checkpoint count with their default
values, and the fields named in ``ignore_on_resume`` (thread and worker counts) may differ.
The model, optimiser and schedule states, the epoch, the best score and the step count
continue from the checkpoint; ``max_steps`` counts optimiser steps over all runs.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import torch

__all__ = ["EpochStats", "fit", "check_resume_config"]

logger = logging.getLogger(__name__)

B = TypeVar("B")


@dataclass
class EpochStats:
    """What one epoch's training did.

    Attributes
    ----------
    epoch : int
        0-based epoch index.
    steps : int
        Optimiser steps so far, over all runs.
    batches : int
        Batches run in this epoch.
    mean_loss : float
        Mean total loss over the epoch's batches.
    running : dict of str to float
        Exponential moving averages (weight 0.1) of the loss parts and of ``"loss"``.
    seconds : float
        Wall time of the epoch's training (validation excluded) [s].
    """

    epoch: int
    steps: int
    batches: int = 0
    mean_loss: float = 0.0
    running: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0


def check_resume_config(
    recorded: str,
    current: str,
    defaults: str,
    ignore: Collection[str],
    where: Path,
) -> None:
    """Refuse to resume a run whose config differs from the one recorded in its checkpoint.

    Parameters
    ----------
    recorded, current, defaults : str
        JSON of the recorded config, of the current one and of the config class's defaults
        (a field missing from ``recorded`` was added since and had its default then).
    ignore : collection of str
        Fields that may differ.
    where : Path
        The checkpoint, for the message.

    Raises
    ------
    ValueError
        Naming the fields that differ.
    """
    before = json.loads(recorded)
    for name, value in json.loads(defaults).items():
        before.setdefault(name, value)
    changed = sorted(
        k for k, v in json.loads(current).items() if before.get(k) != v and k not in ignore
    )
    if changed:
        raise ValueError(
            f"--resume: {where} was trained with other values of {changed}; "
            "resume with the same options, or train into a new --out"
        )


def fit(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.LRScheduler,
    batches: Callable[[int], Iterable[B]],
    loss: Callable[[B], tuple[torch.Tensor, Mapping[str, float]]],
    validate: Callable[[EpochStats], dict[str, Any]],
    payload: Callable[[dict[str, Any]], dict[str, Any]],
    out_dir: str | Path,
    epochs: int,
    steps_per_epoch: int,
    score: Callable[[dict[str, Any]], float],
    higher_is_better: bool,
    config_json: str,
    defaults_json: str,
    ignore_on_resume: Collection[str] = ("threads", "workers"),
    resume: bool = False,
    max_steps: int | None = None,
    clip_grad_norm: float | None = None,
    progress: bool = True,
    name: str = "",
) -> dict[str, Any]:
    """Train ``model``; returns the last validation report (``{}`` if no epoch ran).

    Parameters
    ----------
    model : torch.nn.Module
        Put in train mode for each epoch and in eval mode for its validation.
    optimizer, scheduler
        The scheduler is stepped after every optimiser step.
    batches : callable
        ``batches(epoch)``: the batches of that epoch, in order (seeded by the caller).
    loss : callable
        ``loss(batch) -> (total, parts)``: the loss tensor to minimise and named float parts.
    validate : callable
        ``validate(stats) -> report`` after each epoch (the report is JSON-able).
    payload : callable
        ``payload(report) -> dict``: the weights file content of the current model.
    out_dir : path
        Receives ``last.pt``, ``best.pt`` and ``report.json`` (module docstring).
    epochs, steps_per_epoch : int
        Number of epochs; batches per epoch (for the progress bar).
    score : callable
        ``score(report)``: the number that selects ``best.pt``.
    higher_is_better : bool
        Whether a larger ``score`` is better.
    config_json, defaults_json : str
        JSON of the run's config and of the config class's defaults (resume check; the
        caller records ``config_json`` in the payload as ``train_config``).
    ignore_on_resume : collection of str
        Config fields that may change on resume.
    resume : bool
        Continue from ``out_dir/last.pt`` (module docstring).
    max_steps : int, optional
        Stop after this many optimiser steps in total (the epoch is then validated and
        saved).
    clip_grad_norm : float, optional
        Clip the gradient norm to this before each step.
    progress : bool
        Show a tqdm bar with the running loss parts.
    name : str
        What is trained, for the log and the bar.

    Raises
    ------
    FileNotFoundError
        ``resume`` without ``out_dir/last.pt``.
    ValueError
        ``resume`` with another config than the checkpoint's.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last = out / "last.pt"
    sign = 1.0 if higher_is_better else -1.0
    start, best, step = 0, -math.inf, 0  # best as sign * score
    if resume:
        if not last.is_file():
            raise FileNotFoundError(f"--resume: no checkpoint at {last}")
        ck = torch.load(last, map_location="cpu", weights_only=True)
        check_resume_config(ck["weights"].get("train_config", "{}"), config_json, defaults_json,
                            ignore_on_resume, last)  # fmt: skip
        model.load_state_dict(ck["weights"]["state_dict"])
        optimizer.load_state_dict(ck["optimizer"])
        scheduler.load_state_dict(ck["scheduler"])
        start, step = int(ck["epoch"]) + 1, int(ck.get("step", 0))
        best = sign * float(ck["best"])
        logger.info("%s: resumed from %s at epoch %d", name, last, start + 1)
    report: dict[str, Any] = {}
    for epoch in range(start, epochs):
        model.train()
        stats = EpochStats(epoch=epoch, steps=step)
        it: Iterable[B] = batches(epoch)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(it, desc=f"{name} epoch {epoch + 1}/{epochs}".strip(), unit="batch",
                       total=steps_per_epoch)  # fmt: skip
            it = bar
        t0, total = time.perf_counter(), 0.0
        for batch in it:
            value, parts = loss(batch)
            optimizer.zero_grad(set_to_none=True)
            value.backward()
            if clip_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(model.parameters(), clip_grad_norm)
            optimizer.step()
            scheduler.step()
            step += 1
            stats.batches += 1
            named = {**parts, "loss": float(value.detach())}
            total += named["loss"]
            for k, v in named.items():
                stats.running[k] = 0.9 * stats.running.get(k, v) + 0.1 * v
            if bar is not None:
                bar.set_postfix({k: f"{v:.3f}" for k, v in stats.running.items()})
            if max_steps is not None and step >= max_steps:
                break
        if bar is not None:
            bar.close()
        stats.steps, stats.mean_loss = step, total / max(1, stats.batches)
        stats.seconds = time.perf_counter() - t0
        logger.info(
            "%s epoch %d: %s (%.0f s)", name, epoch + 1,
            ", ".join(f"{k} {v:.3f}" for k, v in stats.running.items()), stats.seconds,
        )  # fmt: skip
        model.eval()
        report = validate(stats)
        logger.info("%s validation: %s", name, json.dumps(report))
        weights = payload(report)
        value = sign * float(score(report))
        if value >= best:
            best = value
            torch.save(weights, out / "best.pt")
        torch.save(
            {
                "weights": weights,
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "epoch": epoch,
                "best": sign * best,
                "step": step,
            },
            last,
        )
        (out / "report.json").write_text(json.dumps(report, indent=2))
        if max_steps is not None and step >= max_steps:
            break
    return report
