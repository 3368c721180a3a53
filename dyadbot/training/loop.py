"""The shared training loop: seeding, DDP, batches, AdamW + schedule, logs, checkpoints, resume.

A model family describes itself as a `TrainTask` and calls `train(task, run_dir, settings)`:

    task = TrainTask(kind="vqvae", build_model=lambda: MyModel(...), dataset=ds,
                     step=lambda model, batch: StepResult(loss, {"rec": ...}),
                     optim=cfg.vq.optim, meta={"config": cfg.to_dict(), ...},
                     evaluate=lambda model: {"val_loss": ...})
    result = train(task, Path("runs/x"), LoopSettings.of(cfg), resume=False)

The loop seeds python/numpy/torch (model construction with `seed` on every rank, then
`seed + rank` for the rest), draws batches in a seeded order that depends only on the step
(DistributedSampler under DDP, one shard per rank), and checkpoints model, optimiser,
scheduler, step and every rank's RNG states, so `resume=True` continues bit-for-bit.
Rank 0 alone writes `train.csv`, `val.csv`, `loss.png`, `meta.json` and checkpoints.

For GPUs: `LoopSettings.precision` runs the steps under torch.autocast (`precision.py`; fp32,
the default on CPU, is the plain path), `workers` prepares batches in prefetching worker
processes (`batches.py`; the same batches as in-process), and SIGTERM/SIGUSR1 end the run
after the current step with a checkpoint and `Preempted` (`preempt.py`), so a scheduler's
requeued job continues with `resume=True`.
"""

from __future__ import annotations

import contextlib
import json
import math
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset, DistributedSampler

from dyadbot.atomic import atomic_output
from dyadbot.errors import InputError
from dyadbot.training import checkpoint as ck
from dyadbot.training import ddp
from dyadbot.training.batches import resolve_workers, step_batches
from dyadbot.training.config import OptimConfig, TrainConfig
from dyadbot.training.curves import CurveLog, plot_curves
from dyadbot.training.precision import Precision
from dyadbot.training.preempt import Preempted, StopSignals


@dataclass
class StepResult:
    """What a task's step returns: the loss to back-propagate and scalar metrics to log.

    `weights` optionally says how many items a metric averages over in this step (default
    1): a logged value is the weighted mean over the steps of its interval, NaN when every
    weight was 0 (a masked stream no window of the interval carried).
    """

    loss: torch.Tensor
    metrics: dict[str, float] = field(default_factory=dict)
    weights: dict[str, float] = field(default_factory=dict)


@dataclass
class TrainTask:
    """What a model family hands to the shared loop.

    kind         checkpoint kind ("vqvae", "face", "transformer"); `dyadbot export` picks
                 the exporter by it
    build_model  makes the model (called after seeding, so initial weights are seeded)
    dataset      items are dicts of tensors (or anything `default_collate` takes);
                 `__getitem__` must be deterministic
    step         (model, batch on device) -> StepResult; the model may be DDP-wrapped, and
                 the step may use torch's global RNG (it is seeded and checkpointed)
    optim        steps, batch size (per process), lr, schedule, clipping
    meta         JSON-ready description saved in every checkpoint and in meta.json
    evaluate     optional (unwrapped model in eval mode, no grad) -> {"val_...": float};
                 runs on rank 0 every `val_every` steps and at the end
    param_groups optional model -> AdamW parameter groups
    before_checkpoint  optional (unwrapped model) -> None, run on every rank before each
                 checkpoint: work the checkpoint should hold that is not trained (the
                 vector-code model's copula, `copula.py`); must be deterministic and leave
                 the random state alone
    """

    kind: str
    build_model: Callable[[], nn.Module]
    dataset: Dataset
    step: Callable[[nn.Module, object], StepResult]
    optim: OptimConfig
    meta: dict
    evaluate: Callable[[nn.Module], dict[str, float]] | None = None
    param_groups: Callable[[nn.Module], list] | None = None
    before_checkpoint: Callable[[nn.Module], None] | None = None


@dataclass(frozen=True)
class LoopSettings:
    """How a run is executed. Only `precision` changes the arithmetic: an fp32 run computes
    the same bytes with any number of workers.

    precision  auto | fp32 | bf16 | fp16 (`precision.py`; auto: bf16 on a GPU with it,
               fp16 on an older GPU, fp32 on CPU)
    workers    batch-loading worker processes; None: 0 on CPU (in-process), a few on CUDA
    prefetch   batches each worker prepares ahead
    """

    seed: int = 0
    log_every: int = 25
    val_every: int = 250
    ckpt_every: int = 250
    keep_checkpoints: int = 3
    progress: bool = True
    device: str = "auto"
    precision: str = "auto"
    workers: int | None = None
    prefetch: int = 4

    @classmethod
    def of(cls, cfg: TrainConfig, progress: bool = True, device: str = "auto",
           precision: str = "auto", workers: int | None = None) -> LoopSettings:
        return cls(cfg.seed, cfg.log_every, cfg.val_every, cfg.ckpt_every, cfg.keep_checkpoints,
                   progress, device, precision, workers)


@dataclass
class TrainResult:
    run_dir: Path
    step: int
    checkpoint: Path | None
    metrics: dict[str, float]  # the last logged training metrics
    val: dict[str, float]  # the last validation metrics
    model: nn.Module  # unwrapped, on its training device


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def lr_lambda(optim: OptimConfig) -> Callable[[int], float]:
    """Linear warm-up over `warmup` steps, then cosine from 1 to `min_lr_ratio`."""
    def f(step: int) -> float:
        if step < optim.warmup:
            return (step + 1) / optim.warmup
        span = max(1, optim.steps - optim.warmup)
        t = min(1.0, (step - optim.warmup) / span)
        return optim.min_lr_ratio + (1 - optim.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * t))
    return f


class BatchOrder:
    """Which dataset indices form the batch of a given step (seeded; depends on step only)."""

    def __init__(self, dataset: Dataset, batch_size: int, seed: int, env: ddp.DistEnv):
        self.sampler = DistributedSampler(dataset, num_replicas=env.world_size, rank=env.rank,
                                          shuffle=True, seed=seed, drop_last=True)
        self.batch_size = batch_size
        self.per_epoch = len(self.sampler) // batch_size
        if self.per_epoch == 0:
            raise InputError(f"only {len(dataset)} training windows for a batch size of "
                             f"{batch_size} on {env.world_size} process(es); add data or lower "
                             "the batch size (--set <model>.optim.batch_size=N)")
        self._epoch, self._order = -1, []

    def indices(self, step: int) -> list[int]:
        epoch, b = divmod(step, self.per_epoch)
        if epoch != self._epoch:
            self.sampler.set_epoch(epoch)
            self._epoch, self._order = epoch, list(self.sampler)
        return self._order[b * self.batch_size:(b + 1) * self.batch_size]


def to_device(batch, device: torch.device):
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, dict):
        return {k: to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, list | tuple):
        return type(batch)(to_device(v, device) for v in batch)
    return batch


def prepare_run_dir(run_dir: Path, resume: bool, env: ddp.DistEnv) -> Path | None:
    """Create the folder; the checkpoint to resume from, or None. Refuses to overwrite a run."""
    run_dir = Path(run_dir)
    found = ck.latest(run_dir)
    if found is not None and not resume:
        raise InputError(f"{run_dir} already holds a training run (newest checkpoint "
                         f"{found.name}); pass --resume to continue it or choose another -o")
    if env.is_main:
        if run_dir.exists() and not run_dir.is_dir():
            raise InputError(f"-o {run_dir} is a file; give a folder for the run")
        run_dir.mkdir(parents=True, exist_ok=True)
    return found if resume else None


def train(task: TrainTask, run_dir: Path, settings: LoopSettings, resume: bool = False,
          env: ddp.DistEnv | None = None) -> TrainResult:
    """Train `task` for `task.optim.steps` steps in total (see the module docstring).

    Raises `Preempted` after the checkpoint of the step in which SIGTERM or SIGUSR1 arrived.
    """
    env = env or ddp.setup(settings.device)
    run_dir = Path(run_dir)
    amp = Precision.of(settings.precision, env.device)
    workers = resolve_workers(settings.workers, env.device)
    resume_from = prepare_run_dir(run_dir, resume, env)
    ddp.barrier(env)

    seed_everything(settings.seed)
    model = task.build_model().to(env.device)
    seed_everything(settings.seed + 1000 * env.rank + 1)
    groups = task.param_groups(model) if task.param_groups else model.parameters()
    opt = torch.optim.AdamW(groups, lr=task.optim.lr, weight_decay=task.optim.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(task.optim))
    start = 0
    if resume_from is not None:
        start = _restore(resume_from, task, model, opt, sched, env, amp)
    order = BatchOrder(task.dataset, task.optim.batch_size, settings.seed, env)
    wrapped = ddp.wrap(model, env)

    train_log = CurveLog(run_dir / "train.csv", start if resume_from else None) if env.is_main else None
    val_log = CurveLog(run_dir / "val.csv", start if resume_from else None) if env.is_main else None
    if env.is_main:
        _write_json(run_dir / "meta.json", {"kind": task.kind, "world_size": env.world_size,
                                            **({"precision": amp.name} if amp.mixed else {}),
                                            **task.meta})
    total = task.optim.steps
    metrics: dict[str, float] = {}
    val: dict[str, float] = {}
    saved: Path | None = resume_from
    bar = _progress(settings.progress and env.is_main, start, total, task.kind)
    acc: dict[str, float] = {}
    weight: dict[str, float] = {}
    n_acc, t0 = 0, time.perf_counter()
    feed = step_batches(task.dataset, order, start, total, workers, settings.prefetch,
                        env.device, settings.seed + 1000 * env.rank + 2)
    with StopSignals() as stop, contextlib.closing(feed), contextlib.closing(bar):
        for step, batch in zip(range(start, total), feed, strict=False):
            batch = to_device(batch, env.device)
            wrapped.train()
            with amp.autocast():
                out = task.step(wrapped, batch)
            if not torch.isfinite(out.loss):
                raise InputError(f"{task.kind}: the loss became {float(out.loss.detach())} at step "
                                 f"{step + 1}; lower the learning rate (--set <model>.optim.lr=...)"
                                 + ("" if not amp.mixed else " or train with --precision fp32"))
            opt.zero_grad(set_to_none=True)
            amp.backward(out.loss)
            amp.step(opt, model.parameters(), task.optim.grad_clip)
            sched.step()
            for k, v in {"loss": float(out.loss.detach()), **out.metrics}.items():
                w = out.weights.get(k, 1.0)
                acc[k] = acc.get(k, 0.0) + v * w  # w = 1: exactly v, as before weights existed
                weight[k] = weight.get(k, 0.0) + w
            n_acc += 1
            done = step + 1
            last = done == total
            if done % settings.log_every == 0 or last:
                metrics = ddp.mean_across({k: v / weight[k] if weight[k] > 0 else math.nan
                                           for k, v in acc.items()}, env)
                if "resets" in metrics:  # a count: report the sum over the interval
                    metrics["resets"] *= n_acc
                metrics["lr"] = sched.get_last_lr()[0]
                metrics["sec_per_step"] = (time.perf_counter() - t0) / n_acc
                if env.is_main:
                    train_log.append({"step": done, **metrics})
                    bar.set_postfix(loss=f"{metrics['loss']:.4f}")
                acc, weight, n_acc, t0 = {}, {}, 0, time.perf_counter()
            if task.evaluate is not None and (done % settings.val_every == 0 or last):
                if env.is_main:
                    val = _evaluate(task, model)
                    val_log.append({"step": done, **val})
                ddp.barrier(env)
            checkpointed = done % settings.ckpt_every == 0 or last
            if checkpointed:
                if task.before_checkpoint is not None:
                    with torch.no_grad(), torch.random.fork_rng(devices=[]):
                        task.before_checkpoint(model)
                saved = _checkpoint(task, done, model, opt, sched, amp, {**metrics, **val},
                                    run_dir, settings, env) or saved
            bar.update(1)
            if stop.agreed(env.world_size, env.device):
                if not checkpointed:
                    saved = _checkpoint(task, done, model, opt, sched, amp, {**metrics, **val},
                                        run_dir, settings, env) or saved
                raise Preempted(stop.received, done, total, saved)
    if start >= total and env.is_main:
        print(f"note: {run_dir} is already at step {start} of {total}; nothing to do "
              "(raise --steps to train further)", file=sys.stderr)
    return TrainResult(run_dir, max(start, total), saved, metrics, val, model)


def _checkpoint(task: TrainTask, done: int, model: nn.Module, opt, sched, amp: Precision,
                metrics: dict[str, float], run_dir: Path, settings: LoopSettings,
                env: ddp.DistEnv) -> Path | None:
    """Every rank's RNG states to rank 0, which writes the checkpoint and the plot; the
    path on rank 0, None elsewhere."""
    rng = ddp.gather_objects(ck.capture_rng(), env)
    path = None
    if env.is_main:
        path = ck.save(ck.Checkpoint(task.kind, done, model.state_dict(), task.meta,
                                     opt.state_dict(), sched.state_dict(), rng, metrics,
                                     scaler=amp.state_dict()), run_dir, settings.keep_checkpoints)
        plot_curves(run_dir / "train.csv", run_dir / "val.csv", run_dir / "loss.png",
                    f"{task.kind} {task.meta.get('stream', '')}".strip())
    ddp.barrier(env)
    return path


def _restore(path: Path, task: TrainTask, model: nn.Module, opt, sched,
             env: ddp.DistEnv, amp: Precision) -> int:
    c = ck.load(path, map_location=env.device)
    if c.kind != task.kind:
        raise InputError(f"{path}: is a {c.kind!r} checkpoint, not {task.kind!r}; "
                         "resume it with the matching command")
    model.load_state_dict(c.model)
    opt.load_state_dict(c.optimizer)
    sched.load_state_dict(c.scheduler)
    sched.lr_lambdas = [lr_lambda(task.optim)]  # --steps may have changed the horizon
    amp.load_state_dict(c.scaler)  # fp16's loss scale (nothing for fp32/bf16)
    if c.rng:
        ck.restore_rng(c.rng[env.rank] if env.rank < len(c.rng) else c.rng[0])
    return c.step


def _evaluate(task: TrainTask, model: nn.Module) -> dict[str, float]:
    was = model.training
    model.eval()
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        out = task.evaluate(model)
    model.train(was)
    return out


def _write_json(path: Path, data: dict) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")


def _progress(enabled: bool, start: int, total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, initial=start, desc=desc, disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, leave=False)
