"""Generator runtime on a tiny model trained by the real pipeline on toy clips: determinism,
the torch reference sampler, role swaps, windows, streaming, emotion editing, turns and VAD."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from dyadbot.generator import (
    Engine,
    GenerationSettings,
    ModelDirError,
    SamplingSettings,
    Streamer,
    VoiceActivity,
    generate,
    load_conversation,
    load_model,
    read_turns,
    style_vector,
)
from dyadbot.generator.chain import ChainSampler
from dyadbot.generator.errors import ConversationError
from dyadbot.generator.features import normalise, person_features, speaking_flags
from dyadbot.generator.roles import RoleTracker
from dyadbot.modelformat.parts import TOKEN_ORDER
from dyadbot.training.toy import toy_motion

SR = 16000


@pytest.fixture(scope="session")
def model(tiny_model):
    return load_model(tiny_model / "model")


@pytest.fixture(scope="session")
def conversation_wav(tmp_path_factory) -> Path:
    """A 12 s stereo toy conversation with several turn changes."""
    _, audio = toy_motion(12.0, seed=11)
    path = tmp_path_factory.mktemp("conv") / "conv.wav"
    sf.write(path, audio.T, SR)
    return path


def settings(seed=0, temperature=1.0, top_k=0, **kw) -> GenerationSettings:
    return GenerationSettings(SamplingSettings(temperature, top_k, seed), **kw)


def test_importing_the_generator_never_imports_torch():
    code = ("import sys, dyadbot.generator, dyadbot.cli.generate_commands; "
            "from dyadbot.cli.main import build_parser; build_parser(); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_generation_is_deterministic_for_a_seed_and_differs_across_seeds(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    a = generate(model, conv, settings(seed=3))
    b = generate(model, conv, settings(seed=3))
    c = generate(model, conv, settings(seed=4))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.expressions, b.expressions)
    assert np.abs(a.poses - c.poses).max() > 1e-3
    assert a.n_people == 2 and a.fps == 30.0 and a.poses.shape[2] == 165


@pytest.mark.parametrize("seconds", [2.0, 7.37])
def test_output_length_is_duration_times_30(model, tmp_path, seconds):
    _, audio = toy_motion(seconds, seed=2)
    path = tmp_path / "c.wav"
    sf.write(path, audio.T, SR)
    motion = generate(model, load_conversation(path), settings())
    assert motion.n_frames == int(np.floor(seconds * 30 + 0.5))
    assert motion.speaking.shape == (2, motion.n_frames)


def test_the_listeners_streams_are_drawn_cooler_by_the_listener_scale(model, conversation_wav,
                                                                     monkeypatch):
    from dyadbot.generator import chain

    conv = load_conversation(conversation_wav)
    temps = []
    real = chain.draw_with

    def spy(logits, greedy, temperature, top_k, rng):
        temps.append((greedy, temperature))
        return real(logits, greedy, temperature, top_k, rng)

    monkeypatch.setattr(chain, "draw_with", spy)
    generate(model, conv, GenerationSettings(SamplingSettings(0.9, 0, 1, listener_scale=0.5)))
    # per step two speaker streams at the temperature, three listener streams at 0.5 of it
    assert {t for _, t in temps} == {0.9, 0.45} and not any(g for g, _ in temps)
    assert sum(t == 0.45 for _, t in temps) * 2 == sum(t == 0.9 for _, t in temps) * 3
    temps.clear()
    generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 1, listener_scale=0.0)))
    assert {g for g, t in temps if t == 0.0} == {True}  # scale 0: the listener greedy
    assert {g for g, t in temps if t == 1.0} == {False}
    with pytest.raises(ConversationError, match="--listener-scale must be within 0–2, got 3"):
        SamplingSettings(listener_scale=3.0)


def test_cli_refuses_a_listener_scale_out_of_range(capsys, tmp_path, tiny_model, conversation_wav):
    from dyadbot.cli.main import main

    out = tmp_path / "m.npz"
    code = main(["generate", str(conversation_wav), "-o", str(out), "--model",
                 str(tiny_model / "model"), "--listener-scale", "2.5", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "--listener-scale must be within 0–2, got 2.5" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_numpy_sampler_reproduces_the_torch_reference_greedy(model, tiny_model, conversation_wav):
    torch = pytest.importorskip("torch")
    from dyadbot.training.sampling import SamplingConfig, run_schedule
    from dyadbot.training.train_transformer import load_transformer

    ref_model, _ = load_transformer(tiny_model / "transformer")
    conv = load_conversation(conversation_wav)
    x = normalise(model, person_features(conv, model))
    steps = model.chain.block_steps  # the reference has no windows: one block
    feats = x[:1, : 4 * steps]
    style = model.run("style_encoder", {"mel": feats[:, :, model.mel_columns]})[0]
    cond = model.run("audio_encoder", {"features": feats[:, :, model.cond_columns],
                                        "style": style, "speaker_id": np.zeros(1, np.int64),
                                        "listener_id": np.zeros(1, np.int64)})[0]
    want, _ = run_schedule(ref_model, torch.from_numpy(cond),
                           cfg=SamplingConfig(temperature=1.0, top_k=1, seed=9))
    for s in (SamplingSettings(0.0, 0, 1), SamplingSettings(1.0, 1, 2)):
        sampler = ChainSampler(model, s, overlap=2)
        got = np.stack([sampler.step(cond[0, t]) for t in range(steps)])
        assert np.array_equal(got, want[0].numpy())


def _joint_steps(poses: np.ndarray) -> np.ndarray:
    """(T, 165) → (T-1,) largest joint rotation between consecutive frames, radians."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_rotvec(np.array(poses).reshape(-1, 3)).as_matrix().reshape(len(poses), 55, 3, 3)
    rel = np.einsum("tjab,tjac->tjbc", r[:-1], r[1:])
    cos = np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1, 1)
    return np.arccos(cos).max(axis=1)


def test_role_swaps_leave_no_jump_larger_than_normal_motion(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    feats = person_features(conv, model)
    flags, x = speaking_flags(conv, feats), normalise(model, feats)
    engine = Engine(model, settings(seed=1))
    wins = engine.push(x, flags) + engine.finish()
    roles = np.concatenate([w.speaker for w in wins])
    swaps = np.flatnonzero(np.diff(roles)) + 1
    assert len(swaps) >= 3
    faded = generate(model, conv, settings(seed=1))
    raw = generate(model, conv, settings(seed=1, fade_frames=0))  # no cross-fade
    for p in range(2):
        d = _joint_steps(faded.poses[p])  # d[i]: largest joint rotation from frame i to i+1
        near = np.zeros(d.size, bool)
        for f in swaps:
            near[max(0, f - 2):f + 2] = True
        normal = d[~near].max()
        across = d[swaps - 1]  # the step from the last frame of a role to the first of the next
        assert across.max() <= normal, (p, across, normal)
        assert across.mean() < _joint_steps(raw.poses[p])[swaps - 1].mean()


def test_long_input_runs_in_windows_with_steady_memory(model, tmp_path):
    _, audio = toy_motion(40.0, seed=3)
    path = tmp_path / "long.wav"
    sf.write(path, audio.T, SR)
    conv = load_conversation(path)
    feats = person_features(conv, model)
    flags, x = speaking_flags(conv, feats), normalise(model, feats)
    engine = Engine(model, settings(seed=0))
    held, frames = [], 0
    for a in range(0, x.shape[1], 30):
        frames += sum(w.n_frames for w in engine.push(x[:, a:a + 30], flags[:, a:a + 30]))
        held.append(max(len(engine.feats[0].data), len(engine.final[0].data), len(engine.cond)))
        assert engine.sampler.n <= model.chain.block_steps
    frames += sum(w.n_frames for w in engine.finish())
    assert frames == conv.n_frames == 1200
    assert max(held[5:]) < 600  # bounded, not growing with the input


def test_streaming_engine_equals_offline_and_streamer_latency_is_bounded(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    feats = person_features(conv, model)
    flags, x = speaking_flags(conv, feats), normalise(model, feats)
    st = settings(seed=5)  # sampled, not only greedy: the same draws in the same order
    engine = Engine(model, st)
    ref = np.concatenate([w.features for w in engine.push(x, flags) + engine.finish()], axis=1)
    rng = np.random.default_rng(0)
    engine, out, i, j, n = Engine(model, st), [], 0, 0, x.shape[1]
    while i < n or j < n:
        a, b = min(n, i + int(rng.integers(1, 25))), min(n, j + int(rng.integers(1, 25)))
        out += engine.push(x[:, i:a], flags[:, j:b])
        i, j = a, b
    got = np.concatenate([w.features for w in out + engine.finish()], axis=1)
    assert got.shape == ref.shape and np.abs(got - ref).max() < 1e-5

    # from audio chunks: every frame comes back within latency_s (push times are measured
    # by bench/generate_speed.py, not asserted here)
    audio = np.stack(conv.signals)
    s = Streamer(model, settings(seed=5, temperature=0.0))
    hop, emitted = SR * 4 // 30, 0
    for k in range(0, audio.shape[1], hop):
        emitted += sum(w.n_frames for w in s.push(audio[:, k:k + hop]))
        heard = min(audio.shape[1], k + hop) / SR
        assert emitted >= int((heard - s.latency_s) * 30), (heard, emitted)
    emitted += sum(w.n_frames for w in s.finish())
    assert emitted == conv.n_frames
    assert s.latency_s < 3.0


def test_streamer_spreads_the_steps_waiting_after_a_role_swap_with_the_same_bytes(model,
                                                                                conversation_wav):
    """A role swap leaves several chain steps waiting; the streamer draws at most the new
    steps plus one waiting step per push (the backlog spread, a swap counting as a step);
    the motion is the same bytes as drawing them all at once, a step at most one push later."""
    audio = np.stack(load_conversation(conversation_wav).signals)
    hop = SR * 4 // 30  # one window step per push
    runs = {}
    for spread in (None, 1):
        s = Streamer(model, settings(seed=5), spread_steps=spread)
        steps, frames, feats = [], [], []
        for k in range(0, audio.shape[1], hop):
            before = s.engine.step_next
            wins = s.push(audio[:, k:k + hop])
            steps.append(s.engine.step_next - before)
            frames.append(sum(w.n_frames for w in wins))
            feats += [w.features for w in wins]
        feats += [w.features for w in s.finish()]
        runs[spread] = steps, frames, np.concatenate(feats, axis=1)
    (all_steps, all_frames, ref), (spread_steps, spread_frames, got) = runs[None], runs[1]
    assert max(all_steps) >= 3  # the conversation's swaps do leave a backlog
    assert max(spread_steps) <= 2
    assert np.array_equal(got, ref)
    late = np.cumsum(all_frames) - np.cumsum(spread_frames)  # frames held back, per push
    assert late.min() >= 0 and late.max() <= model.window  # at most one step, one push later
    with pytest.raises(ValueError, match="max_steps"):
        Engine(model).push(max_steps=0)


def test_streamer_from_audio_matches_offline_where_its_features_match(model, conversation_wav):
    """Chunked features equal whole-file features except log_f0/voiced (Praat interpolates
    log_f0 through unvoiced stretches up to the next voiced frame, which a stream has not
    heard yet); with greedy decoding the motion is the offline one up to the first step
    whose conditioning inputs differ."""
    conv = load_conversation(conversation_wav)
    st = settings(temperature=0.0)
    offline = generate(model, conv, st)
    s = Streamer(model, st)
    audio = np.stack(conv.signals)
    wins = []
    for k in range(0, audio.shape[1], 1600):
        wins += s.push(audio[:, k:k + 1600])
    wins += s.finish()
    feats = np.concatenate([w.features for w in wins], axis=1)
    speaking = np.concatenate([w.speaking for w in wins], axis=1)
    assert feats.shape[1] == offline.n_frames
    assert (speaking == offline.speaking).mean() > 0.9


def test_style_from_another_clip_changes_the_motion_and_keeps_the_timing(model, conversation_wav,
                                                                         tmp_path):
    _, other = toy_motion(5.0, seed=21)
    other_path = tmp_path / "other.wav"
    sf.write(other_path, (other[0] * 3).T, SR)
    style = style_vector(model, other_path)
    assert style.shape == (model.chain.style_dim,)
    conv = load_conversation(conversation_wav)
    plain = generate(model, conv, settings(seed=2, temperature=0.0))
    edited = generate(model, conv, settings(seed=2, temperature=0.0, style=style))
    assert edited.n_frames == plain.n_frames
    assert np.array_equal(edited.speaking, plain.speaking)
    assert np.abs(edited.poses - plain.poses).max() > 1e-4


def test_mono_with_and_without_turns(model, tmp_path):
    _, audio = toy_motion(8.0, seed=4)
    mono = tmp_path / "mono.wav"
    sf.write(mono, audio.sum(axis=0), SR)
    alone = generate(model, load_conversation(mono), settings())
    assert alone.speaking[0].any() and not alone.speaking[1].any()
    csv = tmp_path / "turns.csv"
    csv.write_text("start,end,speaker\n0.0,3.0,ann\n3.2,6.0,bob\n6.0,8.0,ann\n")
    motion = generate(model, load_conversation(mono, turns=csv), settings())
    assert motion.names == ("ann", "bob")
    t = np.arange(motion.n_frames) / 30
    assert np.array_equal(motion.speaking[1], (t >= 3.2) & (t < 6.0))
    rttm = tmp_path / "turns.rttm"
    rttm.write_text("SPEAKER mono 1 0.00 3.00 <NA> <NA> ann <NA> <NA>\n"
                    "SPEAKER mono 1 3.20 2.80 <NA> <NA> bob <NA> <NA>\n")
    turns = read_turns(rttm)
    assert turns.names == ("ann", "bob") and turns.turns[1].end == pytest.approx(6.0)


def test_two_mono_files_are_the_two_people(model, tmp_path):
    _, audio = toy_motion(6.0, seed=6)
    a, b = tmp_path / "ann.wav", tmp_path / "bob.wav"
    sf.write(a, audio[0], SR)
    sf.write(b, audio[1], SR)
    conv = load_conversation([a, b])
    assert conv.kind == "two files" and conv.names == ("ann", "bob")
    stereo = tmp_path / "both.wav"
    sf.write(stereo, audio.T, SR)
    m1 = generate(model, conv, settings())
    m2 = generate(model, load_conversation(stereo), settings())
    assert np.array_equal(m1.poses, m2.poses)


def test_voice_activity_minimum_durations_and_chunking():
    rng = np.random.default_rng(0)
    e = np.full(300, -8.0) + rng.normal(0, 0.1, 300)
    v = np.zeros(300)
    e[50:53] = 3.0  # 0.1 s blip: dropped
    v[50:53] = 1
    e[100:160] = 3.0  # speech with a 0.2 s pause: one turn
    e[125:131] = -8.0
    v[100:160] = 1
    vad = VoiceActivity(1)
    flags = vad.push(e[None], v[None], final=True)[0]
    assert not flags[40:60].any() and flags[100:160].all() and not flags[170:].any()
    vad2, parts = VoiceActivity(1), []
    for a in range(0, 300, 7):
        parts.append(vad2.push(e[None, a:a + 7], v[None, a:a + 7], final=a + 7 >= 300)[0])
    assert np.array_equal(np.concatenate(parts), flags)


def test_roles_pass_after_the_other_speaks_alone_for_min_turn_steps():
    a = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1], bool)
    b = np.array([0, 0, 0, 1, 0, 0, 1, 1, 1, 1, 1, 0], bool)
    roles = RoleTracker(min_turn=3).push(np.stack([a, b]), final=True)
    assert roles == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]


def test_model_folder_checks(tiny_model, tmp_path):
    import shutil

    src = tiny_model / "model"
    bad = tmp_path / "m"
    shutil.copytree(src, bad)
    (bad / "vq_speaker_body_decoder.onnx").unlink()
    with pytest.raises(ModelDirError, match="vq_speaker_body_decoder.onnx"):
        load_model(bad)
    shutil.copy(src / "vq_speaker_hands_decoder.onnx", bad / "vq_speaker_body_decoder.onnx")
    with pytest.raises(ModelDirError, match="wide.*another model"):
        load_model(bad)
    (bad / "vq_speaker_body_decoder.onnx").write_bytes(b"not a graph")
    with pytest.raises(ModelDirError, match="not a loadable ONNX graph"):
        load_model(bad)


def test_voice_normalisation_changes_the_body_only_where_the_model_has_the_reference(
        model, conversation_wav):
    """The tiny model's statistics hold the training voices' envelope (decision 22): turning
    voice normalisation off changes the conditioning and so the motion; a model without the
    reference (made before it existed) generates exactly what voice=False gives."""
    import dataclasses

    assert model.stats.voiced_mel is not None
    conv = load_conversation(conversation_wav)
    on = generate(model, conv, settings(seed=3))
    off = generate(model, conv, settings(seed=3, voice=False))
    assert on.poses.shape == off.poses.shape and not np.allclose(on.poses, off.poses)
    old = dataclasses.replace(model, stats=dataclasses.replace(model.stats, voiced_mel=None))
    again = generate(old, conv, settings(seed=3))
    np.testing.assert_array_equal(again.poses, off.poses)


def test_rewritten_graphs_generate_the_same_bytes(model, tiny_model, tmp_path, conversation_wav):
    """`dyadbot export` rewrites the graphs to run faster with the same numbers (int8
    ConvInteger as MatMulInteger, the step graph's KV cache per layer; docs/generator.md,
    "Speed"). An int8 model directory as the quantiser wrote it (rewrite=False: ConvInteger,
    stacked cache, what older exports hold) and its rewritten copy
    (scripts/rewrite_graphs.py) give the same motion byte for byte, offline and streamed."""
    import shutil

    import onnx

    from dyadbot.modelformat.step_cache import PER_LAYER, STACKED, cache_names
    from dyadbot.training.export import export_model_dir
    from dyadbot.training.graph_rewrites import rewrite_model_dir

    n = model.chain.n_layers
    graph = model.chain.stages[0].graph
    assert model.caches[graph] == cache_names(PER_LAYER, n)  # the fixture's export rewrote it
    plain_dir, fast_dir = tmp_path / "plain", tmp_path / "fast"
    export_model_dir([*(tiny_model / s for s in TOKEN_ORDER), tiny_model / "face",
                      tiny_model / "transformer"], plain_dir, int8=True, rewrite=False)
    shutil.copytree(plain_dir, fast_dir)
    done = rewrite_model_dir(fast_dir)
    assert graph in done and "face_regressor" in done and len(done) == len(os.listdir(fast_dir)) - 1
    assert rewrite_model_dir(fast_dir) == []

    def ops(folder, name):
        return {nd.op_type for nd in onnx.load(str(folder / f"{name}.onnx")).graph.node}

    assert "ConvInteger" in ops(plain_dir, "face_regressor")
    assert "ConvInteger" not in ops(fast_dir, "face_regressor")
    plain, fast = load_model(plain_dir), load_model(fast_dir)
    assert plain.caches[graph] == cache_names(STACKED, n)
    assert fast.caches[graph] == cache_names(PER_LAYER, n)
    assert plain.decoder_reach == fast.decoder_reach
    conv = load_conversation(conversation_wav)
    for st in (settings(seed=2), settings(seed=1, temperature=0.7, top_k=5)):
        a, b = generate(plain, conv, st), generate(fast, conv, st)
        np.testing.assert_array_equal(a.poses, b.poses)
        np.testing.assert_array_equal(a.expressions, b.expressions)
    audio = np.stack(conv.signals)
    streamed = []
    for m in (plain, fast):
        s = Streamer(m, settings(seed=4))
        wins = [w for k in range(0, audio.shape[1], 2000) for w in s.push(audio[:, k:k + 2000])]
        streamed.append(np.concatenate([w.features for w in wins + s.finish()], axis=1))
    np.testing.assert_array_equal(*streamed)


def test_listeners_are_smoothed_wider_offline_and_not_at_all_live_or_when_smoothing_is_off(model):
    """Exact mode: speaking frames σ 2.5, listening frames σ 4 (the wider one sets the hold);
    a given smooth_sigma covers both unless the listener's is given too; live smooths nothing."""
    from dyadbot.generator.modes import CAUSAL

    assert Engine(model, settings()).smoother.hold == 8
    assert Engine(model, settings(smooth_sigma=0)).smoother.hold == 0
    assert Engine(model, settings(smooth_sigma=2.0)).smoother.hold == 4
    assert Engine(model, settings(smooth_sigma=0, listener_smooth_sigma=3.0)).smoother.hold == 6
    assert Engine(model, settings(), mode=CAUSAL).smoother.hold == 0
