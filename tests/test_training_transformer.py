"""Chain transformer: the causal/chain structure, the ablations, the audio look-ahead bound,
the KV cache against the full pass, and a tiny run on synthetic tokens whose loss falls."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from dyadbot.training.encoders import ConditionConfig  # noqa: E402
from dyadbot.training.loop import LoopSettings, train  # noqa: E402
from dyadbot.training.sampling import SamplingConfig, run_schedule  # noqa: E402
from dyadbot.training.train_transformer import TokenClip, token_task  # noqa: E402
from dyadbot.training.transformer import (  # noqa: E402
    LISTENER_STREAMS,
    N_STREAMS,
    SPEAKER_STREAMS,
    VARIANTS,
    ChainConfig,
    ChainGenerator,
    layouts_for,
)

torch.set_num_threads(1)
T_STEPS = 4
COND = ConditionConfig(feature_dim=6, n_mels=4, lookahead_frames=2, audio_width=16,
                       audio_dilations=(1, 2), style_width=8, style_dim=8, style_window_steps=3,
                       n_identities=3, identity_dim=4)


def tiny(variant: str = "full", **kw) -> ChainGenerator:
    cfg = ChainConfig(n_layers=2, n_heads=2, d_model=16, block_steps=8,
                      codebook_sizes=(7, 6, 5, 6, 7), dropout=0.0, variant=variant,
                      condition=COND, **kw)
    torch.manual_seed(1)
    model = ChainGenerator(cfg).double().eval()
    for p in model.parameters():  # larger weights: every allowed path visibly matters
        torch.nn.init.normal_(p, std=0.3)
    return model


def inputs(model: ChainGenerator, steps: int = T_STEPS, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    codes = torch.stack([torch.randint(0, k, (2, steps), generator=g)
                         for k in model.cfg.codebook_sizes], dim=-1)
    feats = torch.randn(2, 4 * steps, COND.feature_dim, generator=g, dtype=torch.float64)
    return codes, feats, torch.tensor([1, 2]), torch.tensor([3, 0])


def logits_of(model, codes, feats, spk, lis):
    with torch.no_grad():
        return model(codes, feats, spk, lis)


def depends(model, target: tuple[int, int], source: tuple[int, int]) -> bool:
    """Does stream target[0]'s logit at step target[1] change with the code at `source`?"""
    codes, feats, spk, lis = inputs(model)
    base = logits_of(model, codes, feats, spk, lis)
    s, t = source
    changed = codes.clone()
    changed[:, t, s] = (changed[:, t, s] + 1) % model.cfg.codebook_sizes[s]
    new = logits_of(model, changed, feats, spk, lis)
    diff = float((base[target[0]][:, target[1]] - new[target[0]][:, target[1]]).abs().max())
    assert diff < 1e-12 or diff > 1e-8, f"ambiguous dependence {diff}"
    return diff > 1e-8


def expected(variant: str, target: tuple[int, int], source: tuple[int, int]) -> bool:
    (s, t), (s2, t2) = target, source
    earlier = t2 < t or (t2 == t and s2 < s)  # TOKEN_ORDER within a step
    if variant == "full":
        return earlier
    if variant == "no-chain":
        return s2 == s and t2 < t
    if variant == "no-speaker-listener-chain":
        return t2 < t or (t2 == t and s2 < s and not (s in LISTENER_STREAMS
                                                       and s2 in SPEAKER_STREAMS))
    if variant == "split":
        return earlier and (s in LISTENER_STREAMS or s2 in SPEAKER_STREAMS)
    raise AssertionError(variant)


@pytest.mark.parametrize("variant", VARIANTS)
def test_dependence_matrix_matches_the_variant(variant):
    """Every (target logit, source code) pair over 3 steps × 5 streams, both ways."""
    model = tiny(variant)
    cells = [(s, t) for t in range(3) for s in range(N_STREAMS)]
    wrong = [(tg, src) for tg in cells for src in cells
             if depends(model, tg, src) != expected(variant, tg, src)]
    assert not wrong, f"{variant}: unexpected dependence (target, source): {wrong[:6]}"


def test_chain_structure_named_cases():
    model = tiny("full")
    sb, sh, lb, lh, lf = range(N_STREAMS)
    # a future token never changes an earlier speaker logit
    assert not depends(model, (sb, 1), (sb, 2))
    assert not depends(model, (sh, 1), (lb, 2))
    # a same-step listener token never changes a speaker logit
    for listener in LISTENER_STREAMS:
        assert not depends(model, (sb, 1), (listener, 1))
        assert not depends(model, (sh, 1), (listener, 1))
    # a same-step speaker token does change the listener logits
    for listener in LISTENER_STREAMS:
        assert depends(model, (listener, 1), (sb, 1))
        assert depends(model, (listener, 1), (sh, 1))


def test_ablations_cut_exactly_what_they_claim():
    sb, sh, lb, lh, lf = range(N_STREAMS)
    nsl = tiny("no-speaker-listener-chain")
    for listener in LISTENER_STREAMS:
        assert not depends(nsl, (listener, 1), (sb, 1))
        assert not depends(nsl, (listener, 1), (sh, 1))
        assert depends(nsl, (listener, 1), (sb, 0))  # the speaker's past still counts
    assert depends(nsl, (lf, 1), (lb, 1))  # the listener's own chain stays
    assert depends(nsl, (sh, 1), (sb, 1))  # so does the speaker's
    nc = tiny("no-chain")
    for s in range(N_STREAMS):
        assert depends(nc, (s, 2), (s, 1))
        assert not any(depends(nc, (s, 2), (o, t)) for o in range(N_STREAMS) if o != s
                       for t in range(3))
    split = tiny("split")
    assert not any(depends(split, (s, 2), (o, 1)) for s in SPEAKER_STREAMS
                   for o in LISTENER_STREAMS)
    assert depends(split, (lb, 1), (sh, 1))


def test_split_has_two_stages_and_every_stream_one_target():
    for variant in VARIANTS:
        targets = [t for lay in layouts_for(variant) for t in lay.targets]
        assert sorted(targets) == list(range(N_STREAMS)), variant
    assert [lay.name for lay in layouts_for("split")] == ["split-speaker", "split-listener"]


@pytest.mark.parametrize("lookahead", [-4, -2, 0, 2, 5])
def test_audio_lookahead_is_bounded(lookahead):
    cond = ConditionConfig(**{**COND.__dict__, "lookahead_frames": lookahead})
    cfg = ChainConfig(n_layers=1, n_heads=2, d_model=16, block_steps=8,
                      codebook_sizes=(5,) * 5, dropout=0.0, condition=cond)
    torch.manual_seed(0)
    model = ChainGenerator(cfg).double().eval()
    codes, feats, spk, lis = inputs(model, steps=6)
    base = logits_of(model, codes, feats, spk, lis)
    for t in range(5):
        first_unseen = 4 * (t + 1) + lookahead  # step t sees frames < 4(t+1) + look-ahead
        if first_unseen < feats.shape[1]:
            later = feats.clone()
            later[:, first_unseen:] += 3.0  # features (mel included, so style too)
            new = logits_of(model, codes, later, spk, lis)
            for s in range(N_STREAMS):
                assert torch.equal(new[s][:, : t + 1], base[s][:, : t + 1]), (t, s)
        last_seen = first_unseen - 1
        if 0 <= last_seen < feats.shape[1]:
            edge = feats.clone()
            edge[:, last_seen] += 3.0
            new = logits_of(model, codes, edge, spk, lis)
            assert float((new[0][:, t] - base[0][:, t]).abs().max()) > 1e-9, t


@pytest.mark.parametrize("variant", VARIANTS)
def test_kv_cache_stepping_matches_full_pass(variant):
    model = tiny(variant).float()
    codes, feats, spk, lis = inputs(model, steps=6)
    with torch.no_grad():
        cond = model.condition(feats.float(), spk, lis)
        full = model.logits(codes, cond)
    _, stepped = run_schedule(model, cond, codes)
    for s in range(N_STREAMS):
        assert torch.allclose(full[s], stepped[s], atol=1e-5), s


def test_sampling_is_seeded_and_honours_given_streams():
    model = tiny("split").float()
    codes, feats, spk, lis = inputs(model, steps=5)
    cond = model.condition(feats.float(), spk, lis).detach()
    a, _ = run_schedule(model, cond, cfg=SamplingConfig(temperature=1.0, top_k=3, seed=4))
    b, _ = run_schedule(model, cond, cfg=SamplingConfig(temperature=1.0, top_k=3, seed=4))
    c, _ = run_schedule(model, cond, cfg=SamplingConfig(temperature=1.0, top_k=3, seed=5))
    assert torch.equal(a, b) and not torch.equal(a, c)
    for s, k in enumerate(model.cfg.codebook_sizes):
        assert int(a[..., s].max()) < k
    forced, _ = run_schedule(model, cond, codes, given=SPEAKER_STREAMS, cfg=SamplingConfig(seed=4))
    assert torch.equal(forced[..., list(SPEAKER_STREAMS)], codes[..., list(SPEAKER_STREAMS)])


def synthetic_tokens(n_clips: int, steps: int, seed: int) -> list[TokenClip]:
    """Codes that follow an audio rule and a chain rule.

    speaker body = 1 when the step's first feature is positive (audio), else 0; speaker hands
    copy the speaker body; the listener body copies the speaker's same-step hands; listener
    hands count up over steps; the listener face is the speaker body one step earlier.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    clips = []
    for _ in range(n_clips):
        feats = rng.normal(size=(4 * steps, COND.feature_dim)).astype(np.float32)
        loud = np.repeat(rng.random(steps) < 0.5, 4)
        feats[:, 0] = np.where(loud, 1.5, -1.5) + 0.1 * feats[:, 0]
        sb = loud[::4].astype(np.int64)
        lh = (np.arange(steps) + rng.integers(0, 4)) % 4
        lf = np.concatenate([[2], sb[:-1]])
        codes = np.stack([sb, sb, sb, lh, lf], axis=1)
        clips.append(TokenClip(codes, feats, feats[:, :COND.n_mels], 1, 2))
    return clips


def test_tiny_model_learns_the_audio_and_chain_rules(tmp_path):
    from dyadbot.training.config import OptimConfig

    cfg = ChainConfig(n_layers=2, n_heads=2, d_model=32, block_steps=6,
                      codebook_sizes=(4,) * 5, dropout=0.0, condition=COND)
    optim = OptimConfig(steps=300, batch_size=16, lr=3e-3, warmup=20)
    task = token_task(cfg, optim, synthetic_tokens(24, 12, 0), synthetic_tokens(6, 12, 1))
    result = train(task, tmp_path / "run", LoopSettings(seed=0, log_every=50, val_every=300,
                                                        ckpt_every=300, progress=False))
    import csv

    with open(tmp_path / "run" / "train.csv") as f:
        rows = list(csv.DictReader(f))
    first, last = float(rows[0]["loss"]), float(rows[-1]["loss"])
    assert last < 0.35 * first, (first, last)
    val = result.val
    assert val["val_ce_speaker_body"] < 0.3, val  # needs the audio
    assert val["val_ce_listener_body"] < 0.3, val  # needs the same-step speaker hands
    assert (tmp_path / "run" / "loss.png").is_file()


def test_token_noise_replaces_whole_input_tokens_with_codes_of_their_stream():
    """`transformer.token_noise` corrupts the inputs only: about p of the tokens become
    random codes within their stream's codebook (a vector code all at once), the rest stay."""
    from dyadbot.errors import InputError
    from dyadbot.training.config import load_config
    from dyadbot.training.train_transformer import noisy_inputs

    sizes = (7, 6, 5, 6, 7)
    torch.manual_seed(0)
    codes = torch.stack([torch.randint(0, k, (64, 50)) for k in sizes], dim=-1)
    assert torch.equal(noisy_inputs(codes, sizes, 0.0), codes)
    noisy = noisy_inputs(codes, sizes, 0.4)
    for s, k in enumerate(sizes):
        assert int(noisy[..., s].min()) >= 0 and int(noisy[..., s].max()) < k
        changed = float((noisy[..., s] != codes[..., s]).float().mean())
        assert abs(changed - 0.4 * (1 - 1 / k)) < 0.03  # a random code may equal the true one
    vec = torch.randint(0, 5, (32, 40, 5, 16))
    out = noisy_inputs(vec, (5,) * 5, 0.5)
    same = (out == vec).all(dim=-1)
    assert 0.4 < float(same.float().mean()) < 0.6  # a hit token is redrawn whole
    assert float((out == vec)[~same].float().mean()) < 0.35  # its numbers: random levels
    with pytest.raises(InputError, match="token_noise must be in"):
        load_config("tiny", ["transformer.token_noise=1.0"])
