"""Word timings (TextGrid, JSON, TSV) and per-frame word embeddings (wordllama, offline)."""

from __future__ import annotations

import json
import logging
import socket

import numpy as np
import pytest

from dyadbot.audio import (
    FeatureConfig,
    TranscriptError,
    Word,
    WordEmbedder,
    extract_features,
    read_words,
    text_frames,
)
from dyadbot.audio import text as text_module
from dyadbot.errors import InputError

WORDS = [Word("hello", 0.5, 1.2), Word("big", 1.3, 1.55), Word("world", 1.6, 2.0)]

TEXTGRID = """File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 2.5
tiers? <exists>
size = 2
item []:
    item [1]:
        class = "IntervalTier"
        name = "phones"
        xmin = 0
        xmax = 2.5
        intervals: size = 1
        intervals [1]:
            xmin = 0
            xmax = 2.5
            text = "x"
    item [2]:
        class = "IntervalTier"
        name = "words"
        xmin = 0
        xmax = 2.5
        intervals: size = 7
        intervals [1]:
            xmin = 0
            xmax = 0.5
            text = ""
        intervals [2]:
            xmin = 0.5
            xmax = 1.2
            text = "hello"
        intervals [3]:
            xmin = 1.2
            xmax = 1.3
            text = "sp"
        intervals [4]:
            xmin = 1.3
            xmax = 1.55
            text = "big"
        intervals [5]:
            xmin = 1.55
            xmax = 1.6
            text = ""
        intervals [6]:
            xmin = 1.6
            xmax = 2.0
            text = "world"
        intervals [7]:
            xmin = 2.0
            xmax = 2.5
            text = ""
"""

SHORT_TEXTGRID = """File type = "ooTextFile"
Object class = "TextGrid"

0
2.5
<exists>
1
"IntervalTier"
"Word"
0
2.5
4
0
0.5
""
0.5
1.2
"hello"
1.3
1.55
"big"
1.6
2.0
"world"
"""

POINT_TEXTGRID = """File type = "ooTextFile"
Object class = "TextGrid"

0
2.5
<exists>
1
"TextTier"
"beats"
0
2.5
1
1.0
"b"
"""


class FakeEmbedder:
    """Deterministic stand-in: one-hot-ish vectors keyed by word length."""

    dim = 64

    def embed(self, words):
        out = np.zeros((len(words), self.dim), np.float32)
        for i, w in enumerate(words):
            out[i, len(w)] = 1.0
        return out


def write_all(tmp_path):
    (tmp_path / "w.TextGrid").write_text(TEXTGRID)
    (tmp_path / "short.TextGrid").write_text(SHORT_TEXTGRID, encoding="utf-16")
    (tmp_path / "w.json").write_text(json.dumps(
        [{"word": w.text, "start": w.start, "end": w.end} for w in WORDS]))
    (tmp_path / "w.tsv").write_text("start\tend\tword\n" + "".join(
        f"{w.start}\t{w.end}\t{w.text}\n" for w in WORDS))
    return [tmp_path / n for n in ("w.TextGrid", "short.TextGrid", "w.json", "w.tsv")]


def test_all_readers_give_the_same_words(tmp_path):
    for path in write_all(tmp_path):
        assert read_words(path) == WORDS, path.name
    (tmp_path / "obj.json").write_text(json.dumps({"words": [
        {"word": "hi", "start": 0, "end": 1}]}))
    assert read_words(tmp_path / "obj.json") == [Word("hi", 0.0, 1.0)]


def test_textgrid_tier_choice(tmp_path):
    (tmp_path / "w.TextGrid").write_text(TEXTGRID)
    assert read_words(tmp_path / "w.TextGrid", tier="phones") == [Word("x", 0.0, 2.5)]
    with pytest.raises(TranscriptError, match="no interval tier named 'lemmas'"):
        read_words(tmp_path / "w.TextGrid", tier="lemmas")


def test_text_frames_line_up_with_word_times():
    frames = text_frames(WORDS, 75, 30.0, FakeEmbedder(), 64)
    t = np.arange(75) / 30
    expected = np.zeros(75, bool)
    for w in WORDS:
        expected |= (t >= w.start) & (t < w.end)
    np.testing.assert_array_equal(frames.mask, expected)
    assert frames.mask[15] and not frames.mask[36] and frames.mask[39] and not frames.mask[47]
    assert np.all(frames.embedding[~frames.mask] == 0)
    for w in WORDS:
        inside = (t >= w.start) & (t < w.end)
        assert np.all(frames.embedding[inside, len(w.text)] == 1.0)


def test_a_word_shorter_than_a_frame_keeps_its_nearest_frame():
    frames = text_frames([Word("a", 0.505, 0.52)], 30, 30.0, FakeEmbedder(), 64)
    assert np.flatnonzero(frames.mask).tolist() == [15]


def test_no_transcript_gives_zeros_and_false_mask():
    feats = extract_features(np.zeros(16000, np.float32), 16000)
    assert feats.text.shape == (30, 256) and not feats.text.any() and not feats.text_mask.any()
    empty = text_frames([], 30, 30.0, None, 128)
    assert empty.embedding.shape == (30, 128) and not empty.mask.any()


def test_wordllama_loads_offline_and_embeds(monkeypatch):
    """The bundled table loads with every network connection refused."""

    def refuse(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    text_module._model.cache_clear()
    root = logging.getLogger()
    before = (list(root.handlers), root.level)
    vecs = WordEmbedder(256).embed(["hello", "Hello,", "world", "...", "don't"])
    assert (list(root.handlers), root.level) == before
    assert vecs.shape == (5, 256) and vecs.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(vecs[[0, 2, 4]], axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(vecs[0], vecs[1])  # case and punctuation folded
    assert not vecs[3].any()  # nothing left of "..."
    assert vecs[0] @ vecs[2] < 0.9
    small = WordEmbedder(64).embed(["hello"])
    assert small.shape == (1, 64)


def test_features_with_a_transcript(tmp_path):
    path = write_all(tmp_path)[2]
    y = np.random.default_rng(0).normal(0, 0.1, 40000).astype(np.float32)
    feats = extract_features(y, 16000, read_words(path), FeatureConfig(text_dim=64))
    assert feats.text.shape == (75, 64) and feats.text_mask.sum() == 21 + 8 + 12
    np.testing.assert_allclose(np.linalg.norm(feats.text[feats.text_mask], axis=1), 1, atol=1e-5)
    assert np.all(feats.text[~feats.text_mask] == 0)
    np.testing.assert_array_equal(feats.stack(["text_mask"])[:, 0], feats.text_mask)
    with pytest.raises(InputError, match="make them match"):
        extract_features(y, 16000, WORDS, FeatureConfig(text_dim=128), FakeEmbedder())


BAD = {
    "missing.json": (None, "no such transcript"),
    "w.srt": ("1\n00:00:00,000 --> 00:00:01,000\nhi\n", "unknown transcript type"),
    "syntax.json": ('[{"word": "a", "start": 0, ', "not valid JSON"),
    "shape.json": ('{"text": "hello"}', "expected a JSON list"),
    "keys.json": ('[{"word": "a", "begin": 0, "end": 1}]', 'keys "word", "start" and "end"'),
    "type.json": ('[{"word": 3, "start": 0, "end": 1}]', "must be a string"),
    "order.json": ('[{"word": "a", "start": 2, "end": 1}]', "is not after start"),
    "neg.json": ('[{"word": "a", "start": -1, "end": 1}]', "non-negative"),
    "nan.tsv": ("0\tnan\ta\n", "finite"),
    "fields.tsv": ("0.1\t0.5\thello\n0.6 0.9 world\n", ":2: expected start<TAB>end<TAB>word"),
    "number.tsv": ("0.1\t0.5\thello\n0.6\tsoon\tworld\n", "line 2: end 'soon' is not a number"),
    "latin1.tsv": (b"0\t1\tcaf\xe9\n", "not UTF-8"),
    "junk.TextGrid": ("hello there", "not a readable TextGrid"),
    "points.TextGrid": (POINT_TEXTGRID, "no interval tier"),
}


def test_each_bad_transcript_raises_one_line(tmp_path):
    for name, (content, text) in BAD.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            path.write_text(content)
        with pytest.raises(TranscriptError) as info:
            read_words(path)
        msg = str(info.value)
        assert isinstance(info.value, InputError)
        assert text in msg and "\n" not in msg and str(path) in msg, (name, msg)
