"""Mixture heads for vector codes (decision 32): each stream's step is drawn from one of K
factorised components, so a step's numbers come from one way of moving, never from between
two. Trained, exported (format version 3) and sampled the same by the torch reference and
the onnxruntime chain."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dyadbot.errors import InputError  # noqa: E402
from dyadbot.generator import (  # noqa: E402
    GenerationSettings,
    SamplingSettings,
    generate,
    load_conversation,
    load_model,
)
from dyadbot.generator.sampling import component_rows  # noqa: E402
from dyadbot.modelformat.parts import TOKEN_ORDER  # noqa: E402
from dyadbot.training import mixture  # noqa: E402

LEVELS, K = 5, 3


@pytest.fixture(scope="module")
def mixture_model(tmp_path_factory):
    """The tiny preset on window FSQ tokenizers with a 3-component mixture head → folder."""
    from conftest import build_tiny_model

    return build_tiny_model(tmp_path_factory.mktemp("mixture_model"),
                            ("vq.arch=window", "vq.quantizer=fsq", f"vq.fsq_levels={LEVELS}",
                             f"transformer.code_mixture={K}"))


@pytest.fixture(scope="module")
def model(mixture_model):
    return load_model(mixture_model / "model")


@pytest.fixture(scope="module")
def conversation_wav(tmp_path_factory):
    from chain_reference import toy_conversation_wav

    return toy_conversation_wav(tmp_path_factory.mktemp("conv"), 10.0, seed=12)


def _packed(weights, comps) -> torch.Tensor:
    return mixture.pack(torch.as_tensor(weights, dtype=torch.float64),
                        torch.as_tensor(comps, dtype=torch.float64))


def test_manifest_says_mixture_head_in_a_newer_format(mixture_model, model):
    m = json.loads((mixture_model / "model" / "manifest.json").read_text())
    assert m["format_version"] == 3  # an older dyadbot refuses it instead of misreading it
    assert m["transformer"]["code_mixture"] == K
    d = model.chain.code_dims
    assert model.chain.mixture and model.chain.widths == (K * (1 + d * LEVELS),) * len(TOKEN_ORDER)


def test_loader_refuses_a_mixture_the_columns_do_not_hold(mixture_model, tmp_path):
    import shutil

    from dyadbot.generator.errors import ModelDirError

    bad = tmp_path / "model"
    shutil.copytree(mixture_model / "model", bad)
    m = json.loads((bad / "manifest.json").read_text())
    m["transformer"]["code_mixture"] = K + 1  # as if hand-edited
    (bad / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelDirError, match="mixture head .4 components. does not fit"):
        load_model(bad)


def test_runtime_sampler_reproduces_the_torch_reference(model, mixture_model, conversation_wav):
    """Greedy (likeliest component, then each number's likeliest level) the onnxruntime chain
    draws the torch reference's codes, and the cache's teacher-forced logits equal the full
    forward pass's."""
    from chain_reference import greedy_runtime_and_reference

    got, want, logits, full, ref = greedy_runtime_and_reference(
        model, mixture_model / "transformer", conversation_wav)
    assert ref.cfg.code_mixture == K
    assert np.array_equal(got, want[0].numpy())
    for s, lg in full.items():
        assert lg.shape[-2:] == (K, 1 + model.chain.code_dims * LEVELS)
        assert torch.allclose(lg, logits[s], atol=1e-4)


def test_generation_is_seeded_and_moves(model, conversation_wav):
    conv = load_conversation(conversation_wav)
    a = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 3)))
    b = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 3)))
    c = generate(model, conv, GenerationSettings(SamplingSettings(1.0, 0, 4)))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.expressions, b.expressions)
    assert not np.array_equal(a.poses, c.poses)
    assert np.isfinite(a.poses).all() and np.std(a.poses, axis=1).max() > 1e-3


def test_mixture_likelihood_sums_the_components():
    """The loss is −log Σ_k π_k Π_d p_k(level_d) / D, counted by hand; with one component it
    is the factorised head's mean cross-entropy per number."""
    gen = torch.Generator().manual_seed(0)
    packed = torch.randn(6, K, 1 + 4 * LEVELS, generator=gen, dtype=torch.float64)
    levels = torch.randint(0, LEVELS, (6, 4), generator=gen)
    weights, comps = mixture.split(packed, 4)
    for i in range(6):
        p = sum(float(weights[i].softmax(-1)[k])
                * np.prod([float(comps[i, k, d].softmax(-1)[levels[i, d]]) for d in range(4)])
                for k in range(K))
        assert float(mixture.nll_per_number(packed[i], levels[i], 4)) == pytest.approx(-np.log(p) / 4)
    one = packed[:, :1]
    ce = torch.nn.functional.cross_entropy(mixture.split(one, 4)[1][:, 0].reshape(-1, LEVELS),
                                           levels.reshape(-1), reduction="none").view(6, 4).mean(1)
    assert torch.allclose(mixture.nll_per_number(one, levels, 4), ce)


def test_a_draw_takes_one_component_whole():
    """Two sharp components (every number low / every number high, weights 1 : 3): each draw
    is one of them entirely, in about their proportion — never half of each."""
    low, high = np.full((6, LEVELS), -30.0), np.full((6, LEVELS), -30.0)
    low[:, 0] = high[:, LEVELS - 1] = 0.0
    row = _packed(np.log([0.25, 0.75]), np.stack([low, high])).numpy()
    rng = np.random.default_rng(1)
    picks = [component_rows(row, 2, 6, False, 1.0, rng).argmax(axis=1) for _ in range(400)]
    kinds = {tuple(p) for p in picks}
    assert kinds == {(0,) * 6, (LEVELS - 1,) * 6}
    share = np.mean([p[0] == LEVELS - 1 for p in picks])
    assert 0.68 < share < 0.82
    greedy = component_rows(row, 2, 6, True, 1.0, rng)
    assert np.array_equal(greedy, high)
    # the torch reference's rule is the same
    from dyadbot.training.sampling import SamplingConfig, pick_component

    batch = torch.from_numpy(np.repeat(row.reshape(1, 2, -1), 400, axis=0))
    chosen = pick_component(batch, 6, SamplingConfig(1.0), torch.Generator().manual_seed(0))
    tops = chosen.argmax(-1)
    assert bool(((tops == 0).all(-1) | (tops == LEVELS - 1).all(-1)).all())
    assert 0.68 < float((tops[:, 0] == LEVELS - 1).double().mean()) < 0.82


def test_copula_reads_the_component_that_made_the_code():
    """`responsible` gives the number logits of the component likeliest to have made a code
    (the copula's transform is taken under it, not under a blend)."""
    low, high = np.full((3, LEVELS), -8.0), np.full((3, LEVELS), -8.0)
    low[:, 0] = high[:, LEVELS - 1] = 0.0
    packed = _packed(np.log([0.5, 0.5]), np.stack([low, high]))[None].repeat(2, 1, 1)
    levels = torch.tensor([[0, 0, 0], [LEVELS - 1] * 3])
    got = mixture.responsible(packed, levels, 3)
    assert torch.equal(got[0], torch.from_numpy(low)) and torch.equal(got[1], torch.from_numpy(high))


def test_a_mixture_needs_vector_codes():
    from dyadbot.training.config import load_config
    from dyadbot.training.transformer import ChainConfig

    with pytest.raises(InputError, match="code_mixture > 1 needs vector codes"):
        ChainConfig(code_mixture=2)
    with pytest.raises(InputError, match="code_mixture must be in 1..64"):
        load_config("tiny", ["transformer.code_mixture=0"])
    assert "code_mixture" not in ChainConfig().to_dict()  # older models described as before


def test_training_a_mixture_on_codebook_tokenizers_is_refused(tiny_model):
    """`--set transformer.code_mixture=2` with one-code (codebook) tokenizers: one line that
    says what to change, before any tokenising or training."""
    from dyadbot.training.config import load_config
    from dyadbot.training.toy import toy_clips
    from dyadbot.training.train_transformer import transformer_task

    cfg = load_config("tiny", ["transformer.code_mixture=2", "transformer.block_size=40"])
    clips = toy_clips(2, 4.0, seed=3, audio=True)
    with pytest.raises(InputError, match="needs vector codes.*vq.quantizer=fsq"):
        transformer_task(cfg, clips, {s: tiny_model / s for s in TOKEN_ORDER})
