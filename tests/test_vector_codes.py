"""Vector codes (decision 26): FSQ tokenizers give D level indices a step per stream; the
chain transformer reads and predicts them, the exporter writes format version 2, and the
onnxruntime generator samples, re-encodes and decodes them. Their numbers are drawn
together through a Gaussian copula estimated from the model's errors (decision 27)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dyadbot.generator import (  # noqa: E402
    GenerationSettings,
    SamplingSettings,
    generate,
    load_conversation,
    load_model,
    style_vector,
)
from dyadbot.generator.errors import ModelDirError  # noqa: E402
from dyadbot.generator.sampling import draw_rows, draw_rows_at, draw_with  # noqa: E402
from dyadbot.modelformat.parts import TOKEN_ORDER  # noqa: E402

LEVELS = 5


@pytest.fixture(scope="module")
def fsq_model(tmp_path_factory):
    """The tiny preset with window-linear FSQ tokenizers (5 levels) for all five streams,
    a few steps each → exported folder."""
    from conftest import build_tiny_model

    return build_tiny_model(tmp_path_factory.mktemp("fsq_model"),
                            ("vq.arch=window", "vq.quantizer=fsq", f"vq.fsq_levels={LEVELS}"))


@pytest.fixture(scope="module")
def model(fsq_model):
    return load_model(fsq_model / "model")


@pytest.fixture(scope="module")
def conversation_wav(tmp_path_factory):
    from chain_reference import toy_conversation_wav

    return toy_conversation_wav(tmp_path_factory.mktemp("conv"), 12.0, seed=11)


def test_manifest_says_vector_codes_and_a_newer_format(fsq_model, model):
    m = json.loads((fsq_model / "model" / "manifest.json").read_text())
    assert m["format_version"] == 2
    dims = {s: m["streams"][s]["code_dims"] for s in TOKEN_ORDER}
    assert len(set(dims.values())) == 1 and dims["speaker_body"] > 1
    assert m["codebook_sizes"] == dict.fromkeys(TOKEN_ORDER, LEVELS)
    assert model.chain.vector and model.chain.code_dims == dims["speaker_body"]
    assert model.chain.widths == (dims["speaker_body"] * LEVELS,) * len(TOKEN_ORDER)
    assert model.decoder_reach == dict.fromkeys(TOKEN_ORDER, 2)  # own step and a neighbour


def test_loader_refuses_a_transformer_that_reads_other_codes(fsq_model, tmp_path):
    bad = tmp_path / "model"
    shutil.copytree(fsq_model / "model", bad)
    m = json.loads((bad / "manifest.json").read_text())
    del m["transformer"]["code_dims"]  # as if trained on one code a step
    (bad / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelDirError, match="the transformer reads 1 number"):
        load_model(bad)


def test_runtime_sampler_reproduces_the_torch_reference(model, fsq_model, conversation_wav):
    """The numpy/onnxruntime chain draws the same vector codes as the torch reference
    (greedy), and teacher-forced logits through the cache equal the full forward pass."""
    from chain_reference import greedy_runtime_and_reference

    got, want, logits, full, _ = greedy_runtime_and_reference(
        model, fsq_model / "transformer", conversation_wav)
    steps = model.chain.block_steps
    assert want.shape == (1, steps, len(TOKEN_ORDER), model.chain.code_dims)
    assert np.array_equal(got, want[0].numpy())
    for s, lg in full.items():
        assert torch.allclose(lg, logits[s], atol=1e-4)


def test_generation_is_seeded_moves_and_swaps_roles(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    a = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 3)))
    b = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 3)))
    c = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 4)))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.expressions, b.expressions)
    assert not np.array_equal(a.poses, c.poses)
    assert np.isfinite(a.poses).all() and a.poses.shape[1] == a.speaking.shape[1]
    assert np.std(a.poses, axis=1).max() > 1e-3  # it moves
    assert a.speaking[0].any() and a.speaking[1].any()  # both speak: the roles swap


def test_style_guidance_runs_on_vector_codes(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    plain = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 0)))
    style = style_vector(model, conversation_wav)
    guided = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 0), style=style,
                                                      style_guidance=3.0))
    assert guided.poses.shape == plain.poses.shape and np.isfinite(guided.poses).all()
    assert not np.array_equal(guided.poses, plain.poses)


def test_draw_rows_follows_the_one_code_rule_per_row():
    rng = np.random.default_rng(0)
    logits = rng.normal(size=(6, LEVELS)) * 3
    assert np.array_equal(draw_rows(logits, True, 1.0, 0, rng), logits.argmax(axis=1))
    assert np.array_equal(draw_rows(logits, False, 1.0, 1, rng), logits.argmax(axis=1))
    # one uniform per row in row order: the same draws as draw_with row by row
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    rows = draw_rows(logits, False, 0.7, 3, a)
    assert rows.tolist() == [draw_with(r, False, 0.7, 3, b) for r in logits]
    # top-k 2 never picks outside each row's two likeliest levels
    top2 = np.argsort(logits, axis=1)[:, -2:]
    picks = np.stack([draw_rows(logits, False, 1.0, 2, rng) for _ in range(200)])
    assert all(set(picks[:, i]) <= set(top2[i]) for i in range(6))


def test_transformer_refuses_tokenizers_that_quantise_differently(fsq_model, tiny_model):
    """All five streams FSQ of one size, or all codebooks: a mix is refused in one line."""
    from dyadbot.errors import InputError
    from dyadbot.training.train_transformer import load_vqs

    paths = {s: tiny_model / s for s in TOKEN_ORDER}
    paths["speaker_body"] = fsq_model / "speaker_body"
    with pytest.raises(InputError, match="must quantise alike.*speaker_body: FSQ"):
        load_vqs(paths)


def test_transition_prior_starts_from_counted_transitions():
    """`code_prior` starts at the training codes' per-number transition log-probabilities:
    a number that always repeats gets its repeat as the likeliest next level, and a stream
    a clip lacks is not counted."""
    from dyadbot.training.train_transformer import TokenClip, transition_logits
    from dyadbot.training.transformer import ChainConfig

    cfg = ChainConfig(codebook_sizes=(LEVELS,) * 5, code_dims=2, code_prior=True)
    codes = np.zeros((40, 5, 2), np.int64)
    codes[:, :, 0] = 3  # number 0 always at level 3
    codes[:, :, 1] = np.arange(40)[:, None] % 2  # number 1 alternates 0, 1, 0, ...
    present = (True, True, True, True, False)
    clip = TokenClip(codes, np.zeros((160, 1), np.float32), np.zeros((160, 1), np.float32),
                     0, 0, (), present)
    p = np.exp(transition_logits([clip], cfg))
    assert p.shape == (5, 2, LEVELS + 1, LEVELS) and np.allclose(p.sum(-1), 1)
    assert p[0, 0, 3].argmax() == 3 and p[0, 0, 3, 3] > 0.9
    assert p[0, 1, 0].argmax() == 1 and p[0, 1, 1].argmax() == 0
    assert p[0, 0, LEVELS].argmax() == 3  # BOS: the level frequencies
    assert np.allclose(p[4], 1 / LEVELS)  # the absent stream: only the pseudo-counts


def _correlated_levels(n: int, rho: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) levels of three numbers whose latent normals correlate: 0 and 1 by rho, 2
    with neither; and the (3, LEVELS) probabilities each number's levels have."""
    from scipy.special import ndtr

    rng = np.random.default_rng(seed)
    cov = np.array([[1, rho, 0], [rho, 1, 0], [0, 0, 1.0]])
    z = rng.multivariate_normal(np.zeros(3), cov, size=n)
    cuts = np.array([-1.2, -0.4, 0.3, 1.0])  # LEVELS - 1 cut points
    levels = (z[..., None] > cuts).sum(-1)
    cdf = np.concatenate([ndtr(cuts), [1.0]])
    p = np.diff(np.concatenate([[0.0], cdf]))
    return levels, np.tile(p, (3, 1))


def test_copula_estimate_finds_numbers_that_move_together():
    """Under a calibrated model, the normal scores of two numbers whose latent values
    correlate (0.8) correlate strongly, and a third, independent number does not."""
    from dyadbot.training.copula import cholesky_factor, normal_scores

    levels, p = _correlated_levels(20000, 0.8, seed=1)
    logits = torch.from_numpy(np.log(np.broadcast_to(p, (len(levels), 3, LEVELS))).copy())
    scores = normal_scores(logits, torch.from_numpy(levels), torch.Generator().manual_seed(0))
    assert abs(float(scores.mean())) < 0.05 and abs(float(scores.std()) - 1) < 0.05
    factor = cholesky_factor(scores)
    corr = (factor @ factor.T).numpy()
    assert np.allclose(np.diag(corr), 1)
    assert 0.6 < corr[0, 1] < 0.85
    assert abs(corr[0, 2]) < 0.05 and abs(corr[1, 2]) < 0.05


def test_copula_draws_keep_each_numbers_distribution_and_move_them_together():
    """Drawn at correlated uniforms, every number keeps its model distribution, and two
    correlated numbers land on matching levels far more often than independent draws do."""
    from scipy.special import ndtr

    rng = np.random.default_rng(2)
    logits = rng.normal(size=(2, LEVELS))
    factor = np.linalg.cholesky(np.array([[1, 0.9], [0.9, 1.0]]))
    n = 20000
    together = np.stack([draw_rows_at(logits, False, 1.0, 0, ndtr(factor @ rng.standard_normal(2)))
                         for _ in range(n)])
    alone = np.stack([draw_rows(logits, False, 1.0, 0, rng) for _ in range(n)])
    p = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    for draws in (together, alone):
        freq = np.stack([np.bincount(draws[:, i], minlength=LEVELS) / n for i in range(2)])
        assert np.abs(freq - p).max() < 0.015
    rank = np.corrcoef(together.T)[0, 1]
    assert rank > 0.6 and abs(np.corrcoef(alone.T)[0, 1]) < 0.05
    # the same uniforms give the same levels as draw_rows' own (one per row, row order)
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    assert np.array_equal(draw_rows(logits, False, 0.8, 3, a),
                          draw_rows_at(logits, False, 0.8, 3, b.random(2)))


def test_exported_copula_is_the_trained_runs_estimate(fsq_model, model):
    """The trainer estimates the copula at each checkpoint (not the identity it starts
    from), and the exported graph turns normals into Φ(L z) with the checkpoint's factor."""
    from scipy.special import ndtr

    from dyadbot.training.train_transformer import load_transformer

    ref, _ = load_transformer(fsq_model / "transformer")
    factor = ref.copula.double().numpy()  # (5, D, D)
    assert ref.cfg.code_copula and model.chain.copula_graph == "code_copula"
    d = model.chain.code_dims
    assert np.allclose(np.triu(factor, 1), 0)  # lower triangular
    assert np.allclose((factor ** 2).sum(-1), 1, atol=1e-5)  # rows of a correlation's factor
    assert not np.allclose(factor, np.eye(d))
    z = np.random.default_rng(3).standard_normal((1, len(TOKEN_ORDER), d)).astype(np.float32)
    got = model.run("code_copula", {"normal": z})[0]
    want = ndtr(np.einsum("sij,bsj->bsi", factor, z.astype(np.float64)))
    assert np.allclose(got, want, atol=1e-5)


def test_a_run_from_before_the_copula_resumes_with_the_identity():
    """A vector-code checkpoint without the copula buffer (trained before decision 27)
    loads into a copula model: its numbers are drawn on their own until re-estimated."""
    from dyadbot.training.transformer import ChainConfig, ChainGenerator

    old = ChainGenerator(ChainConfig(codebook_sizes=(LEVELS,) * 5, code_dims=3, code_prior=True,
                                     code_input="values", d_model=16, n_heads=2, n_layers=1))
    new = ChainGenerator(ChainConfig.from_dict({**old.cfg.to_dict(), "code_copula": True}))
    torch.nn.init.normal_(old.prior)
    new.load_state_dict(old.state_dict())  # strict, as the training loop's resume loads
    assert torch.equal(new.prior, old.prior)
    assert torch.equal(new.copula, torch.eye(3).expand(5, 3, 3))
