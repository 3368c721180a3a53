"""Sub-commands `dyadbot train {vqvae,face,transformer,fgd}` and `dyadbot export`.

torch is imported only inside the command functions, so `dyadbot --help` works without it;
without torch (or onnx/onnxruntime for export) a command says in one line what to install.
The same commands run under `torchrun` for multi-process / multi-node training (DDP).
SIGTERM or SIGUSR1 (a scheduler's preemption notice) ends a train command after the current
step and its checkpoint, with one `stopped:` line and exit code 75
(`dyadbot.training.preempt.EXIT_PREEMPTED`), so a job script can requeue the job; the same
command with `--resume` continues.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib.util
import os
import sys
import warnings
from pathlib import Path

from dyadbot.cli.common import command, output_dir
from dyadbot.errors import InputError

VQ_STREAM_CHOICES = ("speaker_body", "speaker_hands", "listener_face", "listener_body",
                     "listener_hands", "all")
INSTALL_HINT = "pip install 'dyadbot[train]'"
# dyadbot.training.precision.CHOICES, named here so that building the parser does not
# import torch; a test keeps the two in step
PRECISION_CHOICES = ("auto", "fp32", "bf16", "fp16")


def preemptible(cmd):
    """A train command that a stop signal ends with one `stopped:` line and exit code 75."""
    @functools.wraps(cmd)
    def run(args) -> int:
        _need("torch")
        from dyadbot.training.preempt import EXIT_PREEMPTED, Preempted

        try:
            return cmd(args)
        except Preempted as e:
            if int(os.environ.get("RANK", "0")) == 0:
                print(f"stopped: {e}", file=sys.stderr)
            return EXIT_PREEMPTED
    return run


def _need(*modules: str) -> None:
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise InputError(f"this command needs {', '.join(missing)}, which is not installed; "
                         f"run: {INSTALL_HINT}")


def _config(args):
    from dyadbot.training.config import load_config, with_override

    if getattr(args, "threads", None) is not None:
        if args.threads < 1:
            raise InputError(f"--threads must be >= 1, got {args.threads}")
        import torch

        torch.set_num_threads(args.threads)

    if getattr(args, "workers", None) is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0 (0: batches in the training process), "
                         f"got {args.workers}")
    cfg = load_config(args.config, args.set or [])
    if args.steps is not None:
        if args.steps < 1:
            raise InputError(f"--steps must be >= 1, got {args.steps}")
        cfg = with_override(cfg, f"{args.model_key}.optim.steps", args.steps)
    return cfg


def _settings(cfg, args):
    """The loop's settings from the config and the run options of the command line."""
    from dyadbot.training.loop import LoopSettings

    return LoopSettings.of(cfg, not args.no_progress, args.device, args.precision, args.workers)


def _features(cfg):
    """The FeatureConfig every audio model of a run computes its inputs with."""
    from dyadbot.audio import FeatureConfig

    return FeatureConfig(fps=cfg.fps)


def _clips(args, audio: bool, feature_config=None):
    """The usable clips of --data; bad clips are one note each (rank 0 only) and a count."""
    from dyadbot.training.sources import read_clips

    cache = Path(args.feature_cache) if getattr(args, "feature_cache", None) else None
    main = int(os.environ.get("RANK", "0")) == 0  # under torchrun every rank loads the data
    return read_clips(args.data, audio=audio, feature_config=feature_config, cache_dir=cache,
                      notes=main)


@preemptible
def cmd_train_vqvae(args) -> int:
    _need("torch")
    output_dir(args.output, "run folder")
    from dyadbot.training import train_vqvae

    cfg = _config(args)
    clips = _clips(args, audio=False)
    with _process_group(args.device) as env:
        streams = _vq_streams(args.data, clips) if args.stream == "all" else (args.stream,)
        for name in streams:
            run_dir = Path(args.output) / name if args.stream == "all" else Path(args.output)
            _train_and_report(name, lambda name=name: train_vqvae.vqvae_task(cfg, clips, name, str(args.data)),
                              run_dir, cfg, args, env)
    return 0


@contextlib.contextmanager
def _process_group(device: str):
    """The DDP environment of a train command (torchrun's process group, or this process
    alone), left however the command ends."""
    from dyadbot.training import ddp

    env = ddp.setup(device)
    try:
        yield env
    finally:
        ddp.teardown(env)


def _train_and_report(name: str, make_task, run_dir: Path, cfg, args, env) -> None:
    """One run: its loop settings, then its task (`make_task()`), trained; reported on the
    main rank."""
    settings = _settings(cfg, args)
    result = train(make_task(), run_dir, settings, args.resume, env)
    if env.is_main:
        _report(name, result)


def _vq_streams(data, clips) -> tuple[str, ...]:
    """The streams `--stream all` trains: those some clip has data for (with a note if not all)."""
    from dyadbot.modelformat.parts import VQ_STREAMS, stream

    if all(c.motion.speaking.all() or c.marker.speaker_only for c in clips):
        streams = tuple(s for s in VQ_STREAMS if stream(s).role == "speaker")
        warnings.warn(f"{data}: speaker-only data (nobody listens), so only "
                      f"{' and '.join(streams)} are trained", stacklevel=2)
    else:
        streams = VQ_STREAMS
    kept = tuple(s for s in streams if any(c.marker.carries(stream(s)) for c in clips))
    if kept != streams:
        left = [s for s in streams if s not in kept]
        warnings.warn(f"{data}: clip.json marks the {' and '.join(sorted({stream(s).part for s in left}))} "
                      f"of every clip absent, so {' and '.join(left)} are not trained", stacklevel=2)
    if not kept:
        raise InputError(f"--data {data}: no clip carries real data for any VQ stream (see clip.json)")
    return kept


@preemptible
def cmd_train_face(args) -> int:
    _need("torch")
    output_dir(args.output, "run folder")
    from dyadbot.training import train_face

    cfg = _config(args)
    fcfg = _features(cfg)
    clips = _clips(args, audio=True, feature_config=fcfg)
    with _process_group(args.device) as env:
        _train_and_report("face", lambda: train_face.face_task(cfg, clips, str(args.data), fcfg),
                          Path(args.output), cfg, args, env)
    return 0


@preemptible
def cmd_train_transformer(args) -> int:
    _need("torch")
    output_dir(args.output, "run folder")
    from dyadbot.training import train_transformer

    cfg = _config(args)
    if not args.vq:
        raise InputError("train transformer needs the trained VQ-VAEs: --vq RUN_DIR (the folder "
                         "`train vqvae --stream all -o RUN_DIR` wrote) or --vq STREAM=RUN ...")
    vq_paths = _vq_paths(args.vq)
    fcfg = _features(cfg)
    clips = _clips(args, audio=True, feature_config=fcfg)
    with _process_group(args.device) as env:
        _train_and_report("transformer",
                          lambda: train_transformer.transformer_task(cfg, clips, vq_paths, str(args.data), fcfg),
                          Path(args.output), cfg, args, env)
    return 0


@preemptible
def cmd_train_fgd(args) -> int:
    _need("torch", "onnx", "onnxruntime")
    output_dir(args.output, "run folder")
    import torch

    from dyadbot.training.fgd import FgdConfig, export_extractor, train_fgd

    if args.threads is not None:
        if args.threads < 1:
            raise InputError(f"--threads must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    if args.steps is not None and args.steps < 1:
        raise InputError(f"--steps must be >= 1, got {args.steps}")
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0 (0: batches in the training process), "
                         f"got {args.workers}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    export = Path(args.export) if args.export else None
    if export is not None and not (export.parent if str(export.parent) else Path(".")).is_dir():
        raise InputError(f"--export {export}: folder {export.parent} does not exist; create it first")
    cfg = FgdConfig(seed=args.seed, **({"steps": args.steps} if args.steps else {}))
    clips = _clips(args, audio=False)
    result = train_fgd(cfg, clips, Path(args.output), str(args.data), args.resume,
                       not args.no_progress, args.device, args.precision, args.workers)
    _report("fgd", result)
    if export is not None:
        m = export_extractor(result.run_dir, export)
        rec = m["reconstruction"]
        print(f"fgd extractor: held-out reconstruction {rec['val_rec_rad']:.4f} rad mean joint "
              f"error (mean pose: {rec['val_mean_pose_rad']:.4f} rad); ONNX parity "
              f"{m['parity_max_abs']:.2g}")
        print(f"wrote {export / 'manifest.json'}")
    return 0


def _vq_paths(items: list[str]) -> dict[str, Path]:
    """--vq values: STREAM=RUN items, run folders/checkpoints, or a folder of stream folders."""
    from dyadbot.modelformat.parts import VQ_STREAMS
    from dyadbot.training import checkpoint as ck

    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if sep:
            if name not in VQ_STREAMS:
                raise InputError(f"--vq {item}: unknown stream {name!r}; use one of {', '.join(VQ_STREAMS)}")
            out[name] = Path(path)
            continue
        p = Path(item)
        subs = [p / s for s in VQ_STREAMS if (p / s).is_dir()] if p.is_dir() else []
        if subs and ck.latest(p) is None:
            out.update({s.name: s for s in subs})
        else:
            out[str(ck.load(p).meta.get("stream"))] = p
    return out


def cmd_export(args) -> int:
    _need("torch", "onnx", "onnxruntime")
    output_dir(args.output, "model folder")
    from dyadbot.training.export import export_model_dir

    manifest = export_model_dir(args.checkpoints, args.output, int8=args.int8)
    for name, g in manifest.graphs.items():
        extra = f", int8 error {g['int8_max_abs']:.2g}" if g.get("int8_max_abs") is not None else ""
        print(f"{name}: {g['file']} (parity {g['parity_max_abs']:.2g}{extra})")
    print(f"wrote {Path(args.output) / 'manifest.json'}")
    return 0


def train(task, run_dir, settings, resume, env):
    from dyadbot.training.loop import train as run

    return run(task, run_dir, settings, resume, env)


def _report(name: str, result) -> None:
    val = ", ".join(f"{k} {v:.4g}" for k, v in result.val.items())
    loss = result.metrics.get("loss")
    loss_text = f"loss {loss:.4g}" if loss is not None else "no new steps"
    print(f"{name}: step {result.step}, {loss_text}{'; ' + val if val else ''}; "
          f"checkpoint {result.checkpoint}")


def _common(p: argparse.ArgumentParser, model_key: str) -> None:
    p.add_argument("--config", default="default",
                   help="preset (paper, default, tiny) or a .toml/.json file (default: default)")
    p.add_argument("--data", required=True, help="corpus folder, folder of .npz, or one .npz")
    p.add_argument("-o", "--output", required=True, help="run folder (checkpoints, logs, plot)")
    p.add_argument("--steps", type=int, help="total optimiser steps (overrides the config)")
    p.add_argument("--resume", action="store_true", help="continue the run in -o from its newest checkpoint")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a config value, e.g. --set vq.optim.lr=5e-4 (repeatable)")
    p.add_argument("--device", default="auto", help="auto (GPU if any), cpu, cuda or cuda:N")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=int, help="torch CPU threads (default: torch's choice; "
                   "1 is fastest on a busy machine)")
    _run_options(p)
    p.set_defaults(model_key=model_key)


def _run_options(p: argparse.ArgumentParser) -> None:
    """--precision and --workers: how the steps run on a GPU (docs/training.md)."""
    p.add_argument("--precision", choices=PRECISION_CHOICES, default="auto",
                   help="auto (default): bf16 autocast on a GPU that has it, fp16 with loss "
                        "scaling on an older GPU, fp32 on CPU")
    p.add_argument("--workers", type=int, metavar="N",
                   help="processes that prepare batches ahead of the step (default: 0 on CPU, "
                        "in-process; up to 4 per GPU on CUDA)")


def register(sub) -> None:
    train_p = sub.add_parser("train", help="train the generator's models (PyTorch)",
                             description="Train the generator's models. Run the same command "
                             "under `torchrun --nproc_per_node N -m dyadbot.cli.main train ...` "
                             "for DDP (see docs/training.md).")
    train_p.set_defaults(func=lambda args: (train_p.print_help(), 2)[1])
    tsub = train_p.add_subparsers(dest="model", metavar="MODEL", parser_class=type(train_p))
    p = command(tsub, "vqvae", "train one stream's motion VQ-VAE",
                "dyadbot train vqvae --stream speaker_body --data corpus -o runs/vq_speaker_body",
                cmd_train_vqvae)
    p.add_argument("--stream", required=True, choices=VQ_STREAM_CHOICES,
                   help="which stream ('all': each into -o/<stream>)")
    _common(p, "vq")
    p = command(tsub, "face", "train the speaker face regressor (audio → jaw + expression)",
                "dyadbot train face --data corpus -o runs/face", cmd_train_face)
    _common(p, "face")
    p.add_argument("--feature-cache", help="folder to cache audio features in (reused by reruns)")
    p = command(tsub, "transformer", "train the chain transformer on VQ tokens and audio",
                "dyadbot train transformer --data corpus --vq runs/vq -o runs/transformer",
                cmd_train_transformer)
    _common(p, "transformer")
    p.add_argument("--feature-cache", help="folder to cache audio features in (reused by reruns)")
    p.add_argument("--vq", nargs="+", metavar="RUN", default=[],
                   help="trained VQ-VAEs: STREAM=RUN items, run folders or checkpoints, or the "
                        "folder `train vqvae --stream all` wrote")
    p = command(tsub, "fgd", "train the motion autoencoder whose latent codes `dyadbot evaluate` "
                "compares (Fréchet Gesture Distance)",
                "dyadbot train fgd --data corpus -o runs/fgd --export dyadbot/models/fgd",
                cmd_train_fgd)
    p.add_argument("--data", required=True, help="corpus folder, folder of .npz, or one .npz")
    p.add_argument("-o", "--output", required=True, help="run folder (checkpoints, logs, plot)")
    p.add_argument("--export", metavar="DIR", help="then write encoder.onnx + manifest.json here")
    p.add_argument("--steps", type=int, help="total optimiser steps (default 3000)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true", help="continue the run in -o from its newest checkpoint")
    p.add_argument("--device", default="auto", help="auto (GPU if any), cpu, cuda or cuda:N")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=int, help="torch CPU threads (1 is fastest on a busy machine)")
    _run_options(p)
    p = command(sub, "export", "export trained checkpoints to an ONNX model folder",
                "dyadbot export runs/vq runs/face runs/transformer -o model", cmd_export)
    p.add_argument("checkpoints", nargs="+",
                   help="checkpoint files, training run folders, or a folder of run folders "
                        "(what `train vqvae --stream all` writes)")
    p.add_argument("-o", "--output", required=True, help="model folder to write")
    p.add_argument("--int8", action="store_true", help="int8 dynamic quantisation of the weights")


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use `dyadbot train ...`")
