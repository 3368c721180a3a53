"""`dyadbot evaluate` end to end on a tiny synthetic corpus with the tiny generator model,
`dyadbot train fgd`, and bad input (one line, exit 2, no output file)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from dyadbot.cli.main import main
from dyadbot.motion import DyadMotion


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Two 10 s clips (seed 10: both happy and sad turns, for emotion editing): the held-out
    data, and the training data of the baselines."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed")
    from dyadbot.corpus import CorpusSpec, synth_corpus

    root = tmp_path_factory.mktemp("eval") / "corpus"
    synth_corpus(CorpusSpec(root, hours=0.005, seed=10, clip_seconds=10.0), progress=False)
    return root


def test_evaluate_end_to_end(capsys, tmp_path, corpus, tiny_model):  # noqa: F811
    md, js = tmp_path / "eval.md", tmp_path / "eval.json"
    code, out, err = run(capsys, "evaluate", "--model", tiny_model / "model", "--data", corpus,
                         "--train-data", corpus, "--seeds", 2, "--edit-clips", 1, "-o", md,
                         "--json", js, "--quiet", "--record-command")
    assert code == 0, err
    text = md.read_text()
    assert text in out and "dyadbot evaluate --model" in text
    for title in ("### Speaker", "### Listener", "### Speaker → listener coupling", "### Corpus rules"):
        assert title in text
    res = json.loads(js.read_text())
    labels = [r["label"] for r in res["rows"]]
    assert labels == ["ground truth", "ground truth shifted 3 s", "mean pose",
                      "random training clip", "VQ round trip (full)", "full"]
    rows = {r["label"]: r for r in res["rows"]}
    gt, full, mean = rows["ground truth"], rows["full"], rows["mean pose"]
    assert res["clips"] == 2 and full["seeds"] == [0, 1]
    for role in ("speaker", "listener"):
        assert gt[role]["face_l2"] is None and gt[role]["fgd"] >= 0  # no self-comparison
        assert full[role]["fgd"] > 0 and full[role]["fd_pose"] > 0 and full[role]["fd_vel"] > 0
        assert full[role]["var_seeds"] > 0  # two seeds differ
        assert mean[role]["var_time"] == pytest.approx(0, abs=1e-9) and mean[role]["fd_vel"] > 0
        assert -1 <= full[role]["ccc_body"] <= 1
    assert 0 <= full["speaker"]["bc"] <= 1 and 0 <= gt["speaker"]["bc"] <= 1
    assert mean["dyad"]["tlcc_peak"] is None  # constant energy: no correlation
    assert gt["rules"]["stroke_lift"] > gt["rules"]["stroke_control"]  # the corpus's own rule
    assert gt["rules"]["edit_effect_deg"] > 0  # happy strokes go up and open
    assert full["rules"]["edit_effect_deg"] is not None and not res["notes"]
    for line in text.splitlines():  # the command above the tables reproduces them
        if line.startswith("dyadbot evaluate"):
            assert f"--seeds 2 --edit-clips 1 -o {md} --json {js}" in line


def test_evaluate_never_imports_torch():
    code = ("import sys, dyadbot.cli.evaluate_commands, dyadbot.evaluation.runner, "
            "dyadbot.evaluation.extractor as x; x.load_extractor(); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_shipped_extractor_manifest_says_what_it_was_trained_on():
    from dyadbot.evaluation.extractor import load_extractor

    ex = load_extractor()
    t = ex.manifest["training"]
    assert t["corpus"]["seed"] == 0 and t["seed"] == 0 and t["steps"] >= 1000
    rec = ex.manifest["reconstruction"]
    assert rec["val_rec_rad"] < 0.5 * rec["val_mean_pose_rad"]  # it learned something
    z = ex.embed(np.zeros((3, ex.window, ex.input_dim), np.float32))
    assert z.shape == (3, ex.latent_dim)


def test_train_fgd_exports_a_loadable_extractor(capsys, tmp_path, corpus):
    pytest.importorskip("torch")
    from dyadbot.evaluation.extractor import load_extractor

    out = tmp_path / "fgd"
    code, stdout, err = run(capsys, "train", "fgd", "--data", corpus, "-o", tmp_path / "run",
                            "--steps", 20, "--seed", 3, "--export", out, "--no-progress",
                            "--threads", 1)
    assert code == 0, err
    assert "reconstruction" in stdout and (out / "encoder.onnx").is_file()
    ex = load_extractor(out)
    assert ex.manifest["training"]["seed"] == 3 and ex.manifest["training"]["steps"] == 20
    assert ex.manifest["parity_max_abs"] < 1e-4
    code, _, err = run(capsys, "train", "fgd", "--data", corpus, "-o", tmp_path / "run",
                       "--steps", 20, "--no-progress")
    assert code == 2 and "--resume" in err  # an existing run is never overwritten


def _short_clip_corpus(tmp_path, corpus):
    bad = tmp_path / "short_corpus"
    shutil.copytree(corpus, bad)
    clip = sorted(p for p in bad.iterdir() if p.is_dir())[0]
    m = DyadMotion.load(clip / "motion.npz")
    n = 45  # 1.5 s
    DyadMotion(m.fps, m.poses[:, :n], m.expressions[:, :n], m.trans[:, :n], m.betas,
               m.speaking[:, :n], m.names, m.source).save(clip / "motion.npz")
    y, sr = sf.read(clip / "audio.wav")
    sf.write(clip / "audio.wav", y[: int(1.5 * sr)], sr)
    (clip / "words.json").write_text(json.dumps({"names": list(m.names), "words": [[], []]}))
    return bad


def test_bad_input_is_one_line_exit_2_and_no_output(capsys, tmp_path, corpus, tiny_model):  # noqa: F811
    model = tiny_model / "model"
    empty = tmp_path / "empty"
    empty.mkdir()
    broken = tmp_path / "broken_model"
    shutil.copytree(model, broken)
    (broken / "transformer_step.onnx").unlink()
    no_manifest = tmp_path / "not_a_model"
    no_manifest.mkdir()
    bad_fgd = tmp_path / "bad_fgd"
    bad_fgd.mkdir()
    (bad_fgd / "manifest.json").write_text("{not json")
    cases = {
        "missing data": (["--model", model, "--data", tmp_path / "nope"], "no such folder"),
        "no clips": (["--model", model, "--data", empty], "no usable clip"),
        "model file missing": (["--model", broken, "--data", corpus], "transformer_step.onnx"),
        "not a model": (["--model", no_manifest, "--data", corpus], "manifest.json"),
        "clip too short": (["--model", model, "--data", _short_clip_corpus(tmp_path, corpus)],
                           "at least 2 s"),
        "bad extractor": (["--model", model, "--data", corpus, "--fgd", bad_fgd], "FGD extractor"),
        "no model": (["--data", corpus], "--model"),
        "bad seeds": (["--model", model, "--data", corpus, "--seeds", 0], "--seeds"),
        "missing train data": (["--model", model, "--data", corpus, "--train-data", tmp_path / "x"],
                               "--train-data"),
    }
    for name, (argv, words) in cases.items():
        out = tmp_path / f"{name.replace(' ', '_')}.md"
        code, _, err = run(capsys, "evaluate", *argv, "-o", out, "--json", out.with_suffix(".json"),
                           "--quiet", "--edit-clips", 0)
        lines = err.strip().splitlines()
        assert code == 2, (name, err)
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], (name, err)
        assert not out.exists() and not out.with_suffix(".json").exists(), name
        assert not list(tmp_path.glob(f".{out.stem}*")), name
    code, _, err = run(capsys, "evaluate", "--model", model, "--data", corpus, "-o", tmp_path / "t.txt")
    assert code == 2 and "ending in .md" in err


def test_evaluate_on_the_real_beat2_recording(capsys, tmp_path, beat2_npz, tiny_model):  # noqa: F811
    """A BEAT2 folder is speaker-only data: the mono recording is generated as "A talks"
    and A is scored against the real motion; only the speaker table is written."""
    js = tmp_path / "beat2.json"
    code, out, err = run(capsys, "evaluate", "--model", tiny_model / "model", "--data",
                         beat2_npz.parent, "--json", js, "--quiet")
    assert code == 0, err
    assert "### Speaker" in out and "### Listener" not in out
    rows = {r["label"]: r for r in json.loads(js.read_text())["rows"]}
    full, gt = rows["full"]["speaker"], rows["ground truth"]["speaker"]
    assert full["fgd"] > 0 and full["fd_pose"] > 0 and 0 <= full["bc"] <= 1
    assert gt["var_time"] > 0.05  # a real lecturer moves
    assert rows["full"]["listener"]["fgd"] is None


def test_clip_markers_speaker_only_and_faceless_clips_score_only_what_they_hold(
        capsys, tmp_path, corpus, tiny_model):  # noqa: F811
    """A folder made by `dyadbot data` may mix two-person clips with speaker-only ones (BEAT2,
    clip.json roles ["speaker"]) and with clips whose face is not real (Seamless, streams
    face false). The speaker-only clip has no listener; the faceless clip's face is left out
    of every face column but its body counts."""
    from data_fixtures import write_beat2

    from dyadbot.data import ConvertSpec, convert_beat2

    mixed = tmp_path / "mixed"
    shutil.copytree(corpus, mixed)
    first = sorted(p for p in corpus.iterdir() if p.is_dir())[0]
    shutil.copytree(first, mixed / "faceless")
    (mixed / "faceless" / "clip.json").write_text(json.dumps(
        {"roles": ["dyad"], "streams": {"body": True, "hands": True, "face": False}}))
    write_beat2(tmp_path / "beat2", "2_scott_1_1_1", 150,
                [("so", 0.5, 0.9), ("today", 1.0, 1.6), ("we", 3.0, 3.5)])
    convert_beat2(ConvertSpec((tmp_path / "beat2",), tmp_path / "conv", min_seconds=2.0))
    [speaker_only] = [p.parent for p in (tmp_path / "conv").glob("*/motion.npz")]
    shutil.copytree(speaker_only, mixed / "speaker_only")

    def scores(data):
        js = tmp_path / f"{data.name}.json"
        code, _, err = run(capsys, "evaluate", "--model", tiny_model / "model", "--data", data,
                           "--edit-clips", 0, "--json", js, "--quiet")
        assert code == 0, err
        res = json.loads(js.read_text())
        return res, {r["label"]: r for r in res["rows"]}["full"]

    plain_res, plain = scores(corpus)
    res, full = scores(mixed)
    assert res["clips"] == plain_res["clips"] + 2
    # the listener's face: the same clips' faces either way (faceless and speaker-only add none)
    assert full["listener"]["face_l2"] == pytest.approx(plain["listener"]["face_l2"], rel=1e-12)
    assert full["listener"]["ccc_face"] == pytest.approx(plain["listener"]["ccc_face"], rel=1e-12)
    # ... while the faceless clip's body and the speaker-only clip's speaker count
    assert full["listener"]["fd_pose"] != pytest.approx(plain["listener"]["fd_pose"], rel=1e-9)
    assert full["speaker"]["face_l2"] != pytest.approx(plain["speaker"]["face_l2"], rel=1e-9)

    (mixed / "faceless" / "clip.json").write_text('{"roles": ["speaker"]}')  # two people
    code, _, err = run(capsys, "evaluate", "--model", tiny_model / "model", "--data", mixed,
                       "--edit-clips", 0, "--quiet")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "faceless" in err and "person" in err
