"""Training on marked clips (clip.json): speaker-only BEAT2 clips and clips without a real face.

The corpora are made here: toy two-person clips (`dyadbot.training.toy`), a BEAT2 recording
in BEAT2's own layout (`data_fixtures.write_beat2`) converted by `dyadbot data beat2`'s code,
and a toy clip whose clip.json marks the face absent (as Seamless clips are written). One
test uses the real BEAT2 clip in ../shared/data and says so (skipped when it is absent).
"""

from __future__ import annotations

import json
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from data_fixtures import write_beat2

torch = pytest.importorskip("torch")

from dyadbot.cli.main import main  # noqa: E402
from dyadbot.corpus import SkippedClip  # noqa: E402
from dyadbot.data import ConvertSpec, convert_beat2  # noqa: E402
from dyadbot.modelformat.parts import TOKEN_ORDER, VQ_STREAMS, part_dim, stream  # noqa: E402
from dyadbot.training import checkpoint as ck  # noqa: E402
from dyadbot.training.config import load_config  # noqa: E402
from dyadbot.training.curves import read_curve  # noqa: E402
from dyadbot.training.data import (  # noqa: E402
    fit_feature_stats,
    role_windows,
    split_clips,
    stream_windows,
)
from dyadbot.training.encoders import ConditionConfig  # noqa: E402
from dyadbot.training.sources import read_clips  # noqa: E402
from dyadbot.training.toy import write_toy_corpus  # noqa: E402
from dyadbot.training.train_face import face_task  # noqa: E402
from dyadbot.training.transformer import (  # noqa: E402
    LISTENER_STREAMS,
    SPEAKER_STREAMS,
    ChainConfig,
    ChainGenerator,
    stream_loss,
)

torch.set_num_threads(1)
BEAT2_STEM = "2_scott_1_1_1"  # a conversation recording: it listens while the partner talks
LISTENING = (5.0, 9.0)  # seconds without words in the recording below
FACELESS = {"format": "dyadbot-data-clip", "version": 1, "dataset": "seamless", "roles": ["dyad"],
            "speaker_only": False, "streams": {"body": True, "hands": True, "face": False}}
SPEAKER_ONLY_ROW = [True, True, False, False, False]  # TOKEN_ORDER


def _beat2_words() -> list[tuple[str, float, float]]:
    """Words every 0.4 s outside LISTENING, over 12 s."""
    starts = [t for t in np.arange(0.2, 11.6, 0.4) if not LISTENING[0] - 0.3 <= t < LISTENING[1]]
    return [(f"w{k}", round(t, 2), round(t + 0.3, 2)) for k, t in enumerate(starts)]


@pytest.fixture(scope="module")
def beat2_clip(tmp_path_factory) -> Path:
    """One BEAT2 conversation recording (12 s) converted to a speaker-only clip folder."""
    root = tmp_path_factory.mktemp("beat2")
    write_beat2(root / "src", BEAT2_STEM, 360, _beat2_words())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        convert_beat2(ConvertSpec((root / "src",), root / "out", min_seconds=2.0))
    [clip] = [d for d in (root / "out").iterdir() if d.is_dir() and not d.name.startswith(".")]
    return clip


@pytest.fixture(scope="module")
def mixed(tmp_path_factory, beat2_clip) -> Path:
    """Three toy two-person clips, one of them marked faceless, and the BEAT2 clip."""
    root = write_toy_corpus(tmp_path_factory.mktemp("mixed"), n=3, seconds=8.0, seed=60)
    (root / "clip002" / "clip.json").write_text(json.dumps(FACELESS))
    shutil.copytree(beat2_clip, root / beat2_clip.name)
    return root


def _clips(root: Path, audio: bool = False):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no clip of these corpora may be skipped
        return read_clips(root, audio=audio)


def _by_name(clips, name):
    return next(k for k, c in enumerate(clips) if c.name == name)


def test_a_speaker_only_clip_never_gives_listener_windows(mixed, beat2_clip):
    clips = _clips(mixed)
    split = split_clips(clips, 0.0, 0)  # every frame trains
    b = _by_name(clips, beat2_clip.name)
    [seg] = [k for k, s in enumerate(split.train) if s.clip == b]
    speaking = clips[b].motion.speaking[0]
    seq, hop = 64, 8
    quiet = [a for a in range(0, clips[b].n_frames - seq + 1, hop) if speaking[a:a + seq].mean() < 0.5]
    assert quiet, "the recording must hold listening windows for this test to mean anything"
    for name in sorted(VQ_STREAMS, key=lambda n: stream(n).role != "listener"):
        _, windows = stream_windows(clips, split.train, name, 10, seq, hop)
        mine = [a for s, a in windows if s == seg]
        if stream(name).role == "listener":
            assert mine == [], name
            assert any(split.train[s].clip != b for s, _ in windows), name  # the pairs still do
        else:  # the one person is the speaker throughout: every window trains the speaker
            assert mine == list(range(0, clips[b].n_frames - seq + 1, hop)), name
    assert not [w for w in role_windows(clips, split.train, "listener", seq, hop) if w[0] == seg]
    assert clips[b].marker.speaker_only


def test_a_clip_without_a_real_face_trains_no_face_stream(mixed):
    clips = _clips(mixed, audio=True)
    split = split_clips(clips, 0.0, 0)
    f = _by_name(clips, "clip002")
    for name, expect_face_clip in (("listener_face", False), ("listener_body", True)):
        _, windows = stream_windows(clips, split.train, name, 10, 64, 8)
        assert any(split.train[s].clip == f for s, _ in windows) is expect_face_clip, name
    cfg = load_config("tiny")
    with pytest.raises(Exception, match="real face"):
        face_task(cfg, [clips[f]])  # its only clip has no face: nothing to learn from
    full = face_task(cfg, clips).meta["data"]
    rest = face_task(cfg, [c for k, c in enumerate(clips) if k != f]).meta["data"]
    assert full["train_windows"] == rest["train_windows"] and full["clips_without_face"] == 1


@pytest.mark.parametrize("text,why", [
    ('{"roles": ["listener"]}', '"roles" must be'),
    ('{"roles": ["speaker"], "speaker_only": true}', "needs 1 person"),
    ('{"roles": ["dyad"], "speaker_only": true}', '"speaker_only" must be true exactly'),
    ('{"streams": {"face": "no"}}', '"streams" must map'),
    ("{not json", "not readable JSON"),
])
def test_a_malformed_clip_json_skips_its_clip_with_one_note(tmp_path, text, why):
    root = write_toy_corpus(tmp_path / "c", n=2, seconds=6.0, seed=61)
    (root / "clip001" / "clip.json").write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clips = read_clips(root)
    notes = [str(w.message) for w in caught if issubclass(w.category, SkippedClip)]
    assert [c.name for c in clips] == ["clip000"]
    assert len(notes) == 1 and "clip001" in notes[0] and why in notes[0], notes


COND = ConditionConfig(feature_dim=6, n_mels=4, lookahead_frames=2, audio_width=16,
                       audio_dilations=(1, 2), style_width=8, style_dim=8, style_window_steps=3,
                       n_identities=3, identity_dim=4)


def _model(variant: str = "full", absent_token: bool = True) -> ChainGenerator:
    cfg = ChainConfig(n_layers=2, n_heads=2, d_model=16, block_steps=6,
                      codebook_sizes=(7, 6, 5, 6, 7), dropout=0.0, variant=variant,
                      condition=COND, absent_token=absent_token)
    torch.manual_seed(2)
    model = ChainGenerator(cfg).double()
    for p in model.parameters():  # larger weights: every allowed path visibly matters
        torch.nn.init.normal_(p, std=0.3)
    return model


def _batch(model: ChainGenerator, b: int = 3, steps: int = 5, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    codes = torch.stack([torch.randint(0, k, (b, steps), generator=g)
                         for k in model.cfg.codebook_sizes], dim=-1)
    feats = torch.randn(b, 4 * steps, COND.feature_dim, generator=g, dtype=torch.float64)
    return codes, feats, torch.ones(b, dtype=torch.long), torch.zeros(b, dtype=torch.long)


@pytest.mark.parametrize("variant", ["full", "split"])
def test_speaker_only_windows_give_exactly_zero_listener_loss_and_gradient(variant):
    model = _model(variant)
    model.train()
    codes, feats, spk, lis = _batch(model)
    present = torch.tensor([SPEAKER_ONLY_ROW] * codes.shape[0])
    logits = model(codes, feats, spk, lis, None, present)
    loss, metrics = stream_loss(logits, codes, present)
    for s in LISTENER_STREAMS:
        assert metrics[f"ce_{TOKEN_ORDER[s]}"] == 0.0
    speaker_ce = [torch.nn.functional.cross_entropy(logits[s].reshape(-1, logits[s].shape[-1]),
                                                    codes[:, :, s].reshape(-1)) for s in SPEAKER_STREAMS]
    assert torch.allclose(loss, sum(speaker_ce) / len(TOKEN_ORDER))  # weights stay 1/5 each
    loss.backward()
    off, size = model.cfg.offsets, model.cfg.codebook_sizes
    for net in model.stages:
        head = net.head.weight.grad
        for s in range(len(TOKEN_ORDER)):
            rows = slice(off[s], off[s] + size[s])
            # the listener streams' outputs and their codes' embeddings learn nothing...
            if s in LISTENER_STREAMS:
                assert torch.count_nonzero(head[rows]) == 0 and torch.count_nonzero(net.head.bias.grad[rows]) == 0
                assert torch.count_nonzero(net.tok.weight.grad[rows]) == 0
            elif net.layout.targets.get(s) is not None:  # ...the speaker streams' outputs do
                assert torch.count_nonzero(head[rows]) > 0
    if variant == "full":  # the speaker's predictions read the absent listener tokens
        assert torch.count_nonzero(model.stages[0].tok.weight.grad[model.cfg.absent_id]) > 0
    if variant == "split":  # the listener stage predicts only listener streams: untouched
        listener_stage = model.stages[1]
        assert all(torch.count_nonzero(p.grad) == 0 for p in listener_stage.parameters())


def test_absent_streams_are_seen_as_absent_and_carry_no_code():
    model = _model().eval()
    codes, feats, spk, lis = _batch(model)
    solo = torch.tensor([SPEAKER_ONLY_ROW] * codes.shape[0])
    other = codes.clone()
    for s in LISTENER_STREAMS:
        other[..., s] = (other[..., s] + 1) % model.cfg.codebook_sizes[s]
    with torch.no_grad():
        a = model(codes, feats, spk, lis, None, solo)
        b = model(other, feats, spk, lis, None, solo)
        c = model(codes, feats, spk, lis)
    for s in SPEAKER_STREAMS:  # the placeholder codes never leak into the speaker's logits
        assert torch.equal(a[s], b[s])
    # the model is told the listener is absent: the speaker's logits after step 0 differ
    assert float((a[SPEAKER_STREAMS[0]][:, 1:] - c[SPEAKER_STREAMS[0]][:, 1:]).abs().max()) > 1e-6
    with pytest.raises(Exception, match="absent token"):
        _model(absent_token=False)(codes, feats, spk, lis, None, solo)


def test_a_batch_with_every_stream_takes_the_plain_loss_bit_for_bit():
    model = _model(absent_token=False)
    codes, feats, spk, lis = _batch(model)
    everything = torch.ones(codes.shape[0], len(TOKEN_ORDER), dtype=torch.bool)
    logits = model(codes, feats, spk, lis)
    assert torch.equal(model(codes, feats, spk, lis, None, everything)[0], logits[0])
    plain, pm = stream_loss(logits, codes)
    marked, mm = stream_loss(logits, codes, everything)
    assert torch.equal(plain, marked) and pm == mm
    # one window without a listener: the speaker streams keep every token, the listener
    # streams are scored on the other windows alone
    half = everything.clone()
    half[0, list(LISTENER_STREAMS)] = False
    _, hm = stream_loss(logits, codes, half)
    for s in SPEAKER_STREAMS:
        assert math.isclose(hm[f"ce_{TOKEN_ORDER[s]}"], pm[f"ce_{TOKEN_ORDER[s]}"], rel_tol=1e-12)
    for s in LISTENER_STREAMS:
        lg = logits[s][1:]
        want = torch.nn.functional.cross_entropy(lg.reshape(-1, lg.shape[-1]), codes[1:, :, s].reshape(-1))
        assert math.isclose(hm[f"ce_{TOKEN_ORDER[s]}"], float(want.detach()), rel_tol=1e-12)


def test_tokens_of_a_mixed_corpus(mixed, beat2_clip):
    """The speaker-only clip gives one pairing without listener streams, at its speaking
    windows only; the faceless pairs lack the listener face; the others lack nothing."""
    from dyadbot.training.data import IdentityTable
    from dyadbot.training.train_transformer import HOP_STEPS, tokenize
    from dyadbot.training.vqvae import MotionVQVAE

    clips = _clips(mixed, audio=True)
    cfg = load_config("tiny")
    split = split_clips(clips, 0.0, 0)
    stats = fit_feature_stats(clips, split.train)
    torch.manual_seed(0)
    vqs = {name: MotionVQVAE(part_dim(stream(name).part, 10), cfg.vq).eval() for name in TOKEN_ORDER}
    steps, w = 8, cfg.vq.window
    tokens = tokenize(clips, split.train, vqs, stats, cfg.transformer.features, IdentityTable.of(clips),
                      10, steps, w)
    owner = [c.name for c in clips for _ in range(1 if c.marker.speaker_only else 2)]
    assert len(tokens) == len(owner)  # 3 pairs × 2 pairings + 1 speaker-only pairing
    by_clip = {}
    for name, tc in zip(owner, tokens, strict=True):
        by_clip.setdefault(name, []).append(tc)
    [solo] = by_clip[beat2_clip.name]
    assert list(solo.present) == SPEAKER_ONLY_ROW and solo.listener_id == 0 and solo.speaker_id > 0
    assert not solo.codes[:, list(LISTENER_STREAMS)].any()  # placeholders, never encoded
    b = _by_name(clips, beat2_clip.name)
    speaking = clips[b].motion.speaking[0]
    n = clips[b].n_frames // w * w
    want = [a // w for a in range(0, n - steps * w + 1, HOP_STEPS * w)
            if speaking[a:a + steps * w].mean() >= 0.5]
    assert list(solo.starts) == want and len(want) < len(range(0, n - steps * w + 1, HOP_STEPS * w))
    assert all(list(tc.present) == [True] * 4 + [False] for tc in by_clip["clip002"])
    assert all(tc.complete for name in ("clip000", "clip001") for tc in by_clip[name])


def _common(data: Path, steps: int) -> list[str]:
    return ["--config", "tiny", "--data", str(data), "--no-progress", "--steps", str(steps),
            "--set", "log_every=2", "--set", "transformer.block_size=40"]


def _pipeline(data: Path, out: Path, steps: int, vq: Path | None = None) -> None:
    """`dyadbot train vqvae --stream all` (unless `vq` holds its output already), `train
    face`, `train transformer`, `export`."""
    common = _common(data, steps)
    if vq is None:
        vq = out / "vq"
        assert main(["train", "vqvae", "--stream", "all", *common, "-o", str(vq)]) == 0
    assert main(["train", "face", *common, "-o", str(out / "face")]) == 0
    assert main(["train", "transformer", *common, "--vq", str(vq), "-o", str(out / "t")]) == 0
    assert main(["export", str(vq), str(out / "face"), str(out / "t"), "-o", str(out / "model")]) == 0


@pytest.fixture(scope="module")
def mixed_vq(tmp_path_factory, mixed) -> Path:
    """`dyadbot train vqvae --stream all` on the mixed corpus (6 steps): made once for the
    CLI pipeline test and the torchrun test, which only read it."""
    vq = tmp_path_factory.mktemp("mixed_vq") / "vq"
    assert main(["train", "vqvae", "--stream", "all", *_common(mixed, 6), "-o", str(vq)]) == 0
    return vq


def _signature(model_dir: Path) -> dict:
    """Every graph's input and output names, types and ranks."""
    import onnxruntime as ort

    out = {}
    for f in sorted(model_dir.glob("*.onnx")):
        sess = ort.InferenceSession(str(f), providers=["CPUExecutionProvider"])
        out[f.name] = ([(i.name, i.type, len(i.shape)) for i in sess.get_inputs()],
                       [(o.name, o.type, len(o.shape)) for o in sess.get_outputs()])
    return out


@pytest.mark.slow
def test_a_mixed_corpus_trains_exports_and_generates_through_the_cli(mixed, mixed_vq, tmp_path):
    """`dyadbot train vqvae|face|transformer` on a mixed corpus, then export and the runtime:
    the exported graphs have the same inputs and outputs as a model of plain clips."""
    import soundfile as sf

    from dyadbot.generator import (
        GenerationSettings,
        SamplingSettings,
        generate,
        load_conversation,
        load_model,
    )
    from dyadbot.training.toy import toy_motion

    _pipeline(mixed, tmp_path / "mixed", 6, vq=mixed_vq)
    run = tmp_path / "mixed" / "t"
    rows = read_curve(run / "train.csv")
    assert [r["step"] for r in rows] == [2, 4, 6]
    assert all(math.isfinite(r[k]) for r in rows for k in r)
    meta = ck.load(run).meta
    assert meta["chain_config"]["absent_token"] is True
    data = meta["data"]
    assert data["speaker_only_clips"] == 1 and data["clips_without_face"] == 1
    assert data["pairings_without_listener_body"] == 1 and data["pairings_without_listener_face"] == 3
    assert ck.load(mixed_vq / "listener_face").meta["data"]["clips_without_face"] == 1

    plain = tmp_path / "plain"
    for name in ("clip000", "clip001"):
        shutil.copytree(mixed / name, plain / "corpus" / name)
    _pipeline(plain / "corpus", plain, 2)
    assert "absent_token" not in ck.load(plain / "t").meta["chain_config"]
    assert _signature(tmp_path / "mixed" / "model") == _signature(plain / "model")
    got = json.loads((tmp_path / "mixed" / "model" / "manifest.json").read_text())["transformer"]
    want = json.loads((plain / "model" / "manifest.json").read_text())["transformer"]
    assert got.keys() == want.keys() and got["bos_id"] == got["vocab_size"]
    _, audio = toy_motion(3.0, seed=62)
    sf.write(tmp_path / "conv.wav", audio.T, 16000)
    motion = generate(load_model(tmp_path / "mixed" / "model"), load_conversation(tmp_path / "conv.wav"),
                      GenerationSettings(SamplingSettings(1.0, 0, 0)))
    assert motion.n_people == 2 and np.isfinite(motion.poses).all()


def test_plain_clips_give_the_windows_of_the_speaking_rule(mixed, tmp_path):
    """Clips without clip.json (and clips whose clip.json says two people, every part) keep
    the speaking rule and train the same bytes. A guard of unchanged behaviour: the windows
    part holds on the old code too (byte-identity against the previous commit was checked
    outside the suite, docs/training.md)."""
    clips = _clips(mixed)
    plain = [c for c in clips if c.name in ("clip000", "clip001")]
    split = split_clips(plain, 0.0, 0)
    for name in VQ_STREAMS:
        arrays, windows = stream_windows(plain, split.train, name, 10, 64, 8)
        want = []
        for s, seg in enumerate(split.train):
            speaking = plain[seg.clip].motion.speaking[seg.person]
            want += [(s, a) for a in range(seg.start, seg.end - 64 + 1, 8)
                     if (speaking[a:a + 64].mean() >= 0.5) == (stream(name).role == "speaker")]
        assert windows == want, name
    dyad = write_toy_corpus(tmp_path / "dyad", n=2, seconds=8.0, seed=60)
    for d in ("clip000", "clip001"):
        (dyad / d / "clip.json").write_text(json.dumps({**FACELESS, "streams": {"face": True}}))
    marked = _clips(dyad)
    assert all(c.marker == plain[0].marker for c in marked)
    cfg = load_config("tiny", ["vq.optim.steps=3"])
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.train_vqvae import vqvae_task

    a = train(vqvae_task(cfg, plain, "listener_body"), tmp_path / "a", LoopSettings.of(cfg, progress=False))
    b = train(vqvae_task(cfg, marked, "listener_body"), tmp_path / "b", LoopSettings.of(cfg, progress=False))
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k]), k


@pytest.mark.beat2
def test_the_real_beat2_clip_converts_to_speaker_only_training_data(beat2_npz, tmp_path):
    """Uses the real BEAT2 clip in ../shared/data (skipped when it is absent)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        convert_beat2(ConvertSpec((beat2_npz.parent,), tmp_path / "out"))
    clips = _clips(tmp_path / "out")
    assert clips and all(c.marker.speaker_only and c.motion.n_people == 1 for c in clips)
    split = split_clips(clips, 0.0, 0)
    for name in VQ_STREAMS:
        _, windows = stream_windows(clips, split.train, name, 10, 64, 8)
        if stream(name).role == "listener":
            assert windows == []
        else:
            assert len(windows) == sum(len(range(0, c.n_frames - 63, 8)) for c in clips)


@pytest.mark.slow
def test_torchrun_trains_the_split_transformer_on_a_mixed_corpus(mixed, mixed_vq, tmp_path):
    """Two processes (gloo), two stages (the `split` ablation) on the mixed corpus: masked
    batches keep every parameter in the graph (the `split` listener stage may get an
    all-zero gradient), as DDP needs; both ranks' RNG states are saved and rank 0 alone
    reports. This is also test_training_ddp's torchrun run of the split transformer (the
    corpus holds plain two-person clips too), so that one torchrun serves both. The
    VQ-VAEs are the CLI pipeline test's (`mixed_vq`)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--standalone",
           "-m", "dyadbot.cli.main", "train", "transformer", "--config", "tiny",
           "--set", "ablation=split", "--set", "log_every=2", "--data", str(mixed),
           "--vq", str(mixed_vq), "-o", str(tmp_path / "t"), "--steps", "4",
           "--device", "cpu", "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    c = ck.load(tmp_path / "t")
    assert c.step == 4 and len(c.rng) == 2 and c.meta["chain_config"]["absent_token"] is True
    assert c.meta["config"]["ablation"] == "split"
    assert proc.stdout.count("transformer: step 4") == 1
    assert all(math.isfinite(r["loss"]) for r in read_curve(tmp_path / "t" / "train.csv"))


def test_masked_training_is_seeded_and_resumes_bit_for_bit(tmp_path):
    """Token clips with and without listeners: the same seed gives the same weights, and
    10 steps + --resume + 10 equal 20 straight (the absent token and masked loss included)."""
    from dyadbot.training.loop import LoopSettings, train
    from dyadbot.training.train_transformer import TokenClip, chain_config, token_task

    cfg = load_config("tiny", ["ckpt_every=10", "log_every=5", "val_every=10",
                               "transformer.optim.steps=20"])
    mcfg = ChainConfig.from_dict({**chain_config(cfg, feature_dim=6, n_identities=2, codebook_size=8,
                                                 n_mels=5).to_dict(), "absent_token": True})
    rng = np.random.default_rng(0)

    def clip(solo: bool) -> TokenClip:
        codes = rng.integers(0, 8, (12, 5))
        if solo:
            codes[:, list(LISTENER_STREAMS)] = 0
        return TokenClip(codes, rng.normal(size=(48, 6)).astype(np.float32),
                         rng.normal(size=(48, 5)).astype(np.float32), 1, 0 if solo else 2,
                         present=tuple(SPEAKER_ONLY_ROW) if solo else (True,) * 5)

    data = [clip(False), clip(True), clip(False), clip(True)]

    def run(folder: Path, resume: bool = False):
        task = token_task(mcfg, cfg.transformer.optim, data, data[:2])
        return train(task, folder, LoopSettings.of(cfg, progress=False), resume=resume)

    straight, again = run(tmp_path / "a"), run(tmp_path / "c")
    (tmp_path / "b" / "checkpoints").mkdir(parents=True)
    shutil.copy(tmp_path / "a" / "checkpoints" / "step_0000010.pt", tmp_path / "b" / "checkpoints")
    resumed = run(tmp_path / "b", resume=True)
    for other in (again, resumed):
        for k, v in straight.model.state_dict().items():
            assert torch.equal(v, other.model.state_dict()[k]), k
    rows = read_curve(tmp_path / "a" / "train.csv")
    assert all(math.isfinite(r["ce_listener_body"]) and r["ce_listener_body"] > 0 for r in rows)
    assert "val_ce_listener_face" in straight.val  # scored on the window that has a listener
    with pytest.raises(Exception, match="absent_token"):
        token_task(ChainConfig.from_dict({**mcfg.to_dict(), "absent_token": False}),
                   cfg.transformer.optim, data)
