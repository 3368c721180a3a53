"""Generator speed: offline multiple of real time, streaming step latency, peak memory.

    python bench/generate_speed.py [--model DIR] [--minutes 10] [--threads 1]

Without --model it uses dyadbot/models/default/ when that exists, else it builds an
UNTRAINED default-preset model directory (one optimiser step of each model on toy clips,
exported with `dyadbot export`'s code; cached in $TMPDIR/dyadbot-bench/) and says
so: speed depends on the sizes, not on the weights. The conversation is synthesised: two
people alternating toy "speech" (harmonic tones under a syllable envelope) on a stereo
track. Peak memory is the process's maximum resident set size (ru_maxrss) after a
`--minutes` conversation, measured in a fresh subprocess.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = Path(tempfile.gettempdir()) / "dyadbot-bench" / "untrained-default"


def build_untrained(out: Path, int8: bool = False) -> Path:
    """One training step of every model of the default preset on toy clips, exported."""
    import shutil

    import torch

    from dyadbot.modelformat.parts import TOKEN_ORDER
    from dyadbot.training.config import load_config
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_face import face_task
    from dyadbot.training.train_transformer import run
    from dyadbot.training.train_vqvae import vqvae_task

    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="untrained-"))
    try:
        clips = toy_clips(4, 12.0, seed=1, audio=True)
        cfg = load_config("default", ["vq.optim.steps=1", "face.optim.steps=1",
                                      "transformer.optim.steps=1", "transformer.optim.batch_size=2",
                                      "vq.optim.batch_size=2", "face.optim.batch_size=2",
                                      "log_every=1", "val_every=1", "ckpt_every=1"])
        settings = LoopSettings.of(cfg, progress=False)
        runs = [train(vqvae_task(cfg, clips, s), work / s, settings).run_dir for s in TOKEN_ORDER]
        runs.append(train(face_task(cfg, clips), work / "face", settings).run_dir)
        run(cfg, clips, work / "transformer", settings,
            vq_paths={s: work / s for s in TOKEN_ORDER})
        runs.append(work / "transformer")
        out.parent.mkdir(parents=True, exist_ok=True)
        export_model_dir(runs, out, int8=int8)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def synth_conversation(seconds: float, sr: int = 16000, seed: int = 0) -> np.ndarray:
    """(2, N) float32: A and B take ~2 s turns of syllable-modulated harmonic tones."""
    rng = np.random.default_rng(seed)
    n = int(seconds * sr)
    t = np.arange(n) / sr
    out = rng.normal(0, 1e-3, (2, n)).astype(np.float32)
    edges = np.cumsum(rng.uniform(1.2, 3.0, int(seconds / 1.2) + 2))
    who = np.searchsorted(edges, t) % 2
    for p, f0 in ((0, 120.0), (1, 200.0)):
        env = np.clip(np.sin(2 * np.pi * 4.2 * t + p), 0, None) * (who == p)
        tone = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in (1, 2, 3))
        out[p] += (0.3 * env * tone).astype(np.float32)
    return out


def offline(model_dir: Path, seconds: float, threads: int) -> dict:
    import soundfile as sf

    from dyadbot.generator import GenerationSettings, generate, load_conversation, load_model
    from dyadbot.generator.engine import Engine
    from dyadbot.generator.features import normalise, person_features, speaking_flags

    model = load_model(model_dir, threads=threads)
    with tempfile.TemporaryDirectory() as tmp:
        wav = Path(tmp) / "conv.wav"
        sf.write(wav, synth_conversation(seconds).T, 16000)
        conv = load_conversation(wav)
        generate(model, load_conversation(wav))  # warm-up (first-call set-up)
        t0 = time.perf_counter()
        feats = person_features(conv, model)
        flags = speaking_flags(conv, feats)
        x = normalise(model, feats)
        t1 = time.perf_counter()
        engine = Engine(model, GenerationSettings())
        engine.push(x, flags)
        engine.finish()
        t2 = time.perf_counter()
        generate(model, conv)
        t3 = time.perf_counter()
    return {"seconds": seconds, "features_s": t1 - t0, "engine_s": t2 - t1, "total_s": t3 - t2,
            "x_realtime_total": seconds / (t3 - t2), "x_realtime_engine": seconds / (t2 - t1)}


def streaming(model_dir: Path, seconds: float, threads: int, spread: int | None = 1) -> dict:
    """Push one window step of audio at a time; `spread`: the streamer's backlog spread
    (`spread_steps`, None: every waiting step in the push that frees it, the old way)."""
    from dyadbot.generator import Streamer, load_model

    model = load_model(model_dir, threads=threads)
    audio = synth_conversation(seconds, seed=1)
    hop = int(16000 * model.window / model.fps)  # one window step of audio per push
    s = Streamer(model, spread_steps=spread)
    lat = []
    for k in range(0, audio.shape[1], hop):
        t = time.perf_counter()
        s.push(audio[:, k:k + hop])
        lat.append(time.perf_counter() - t)
    s.finish()
    lat_ms = np.asarray(lat[10:]) * 1e3  # skip the first pushes (warm-up)
    return {"pushes": len(lat), "push_audio_ms": 1e3 * hop / 16000,
            "p50_ms": float(np.percentile(lat_ms, 50)), "p99_ms": float(np.percentile(lat_ms, 99)),
            "max_ms": float(lat_ms.max()), "latency_s": s.latency_s}


def peak_memory(model_dir: Path, minutes: float, threads: int) -> dict:
    code = (f"import sys, resource; sys.path.insert(0, {str(REPO / 'bench')!r}); "
            f"import generate_speed as g; from pathlib import Path; "
            f"r = g.offline(Path({str(model_dir)!r}), {minutes * 60.0}, {threads}); "
            f"r['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024; "
            f"import json; print(json.dumps(r))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", help="model directory (default: shipped default or an untrained one)")
    ap.add_argument("--minutes", type=float, default=10.0, help="conversation for peak memory")
    ap.add_argument("--seconds", type=float, default=60.0, help="conversation for speed")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime threads per graph")
    ap.add_argument("--int8", action="store_true", help="untrained model exported with --int8")
    ap.add_argument("--skip-memory", action="store_true")
    args = ap.parse_args()
    if args.model:
        model_dir, note = Path(args.model), "given model"
    elif (REPO / "dyadbot" / "models" / "default" / "manifest.json").is_file():
        model_dir, note = REPO / "dyadbot" / "models" / "default", "shipped default model"
    else:
        model_dir = CACHE.with_name(CACHE.name + ("-int8" if args.int8 else ""))
        note = "UNTRAINED default-preset model (no trained default is shipped yet)"
        if not (model_dir / "manifest.json").is_file():
            print(f"building {note} in {model_dir} ...", file=sys.stderr)
            build_untrained(model_dir, int8=args.int8)
    print(f"model: {model_dir} ({note}); onnxruntime threads {args.threads}")
    off = offline(model_dir, args.seconds, args.threads)
    print(f"offline {off['seconds']:.0f} s: features {off['features_s']:.2f} s, engine "
          f"{off['engine_s']:.2f} s ({off['x_realtime_engine']:.1f}x), total {off['total_s']:.2f} s "
          f"= {off['x_realtime_total']:.1f}x real time (target >= 30x, issue 13)")
    # the streamer as shipped, and in the same process the old way (no backlog spread)
    for spread, label in ((1, "streaming"), (None, "  without the backlog spread")):
        st = streaming(model_dir, min(args.seconds, 30.0), args.threads, spread)
        print(f"{label}: {st['pushes']} pushes of {st['push_audio_ms']:.0f} ms audio; step p50 "
              f"{st['p50_ms']:.1f} ms, p99 {st['p99_ms']:.1f} ms, max {st['max_ms']:.1f} ms (target "
              f"p99 <= 30 ms); algorithmic latency {st['latency_s']:.2f} s")
    if not args.skip_memory:
        mem = peak_memory(model_dir, args.minutes, args.threads)
        print(f"{args.minutes:g}-minute conversation: total {mem['total_s']:.1f} s "
              f"({mem['x_realtime_total']:.1f}x), peak RSS {mem['peak_rss_mb']:.0f} MB")


if __name__ == "__main__":
    main()
