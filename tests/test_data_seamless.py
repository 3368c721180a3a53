"""`dyadbot data seamless`: Seamless Interaction participants (plain folders and webdataset tar
shards) become two-person clips that the training reader loads.

Every file is made here in the published layout (tests/data_fixtures.py). Checked: pairing
(also across shards and across runs), the SMPL-H → SMPL-X mapping joint by joint, the
validity rule, 48 kHz audio, speaking flags, resumability, `--jobs 2` = `--jobs 1` byte for
byte, and every bad input as one line with the run going on.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from data_fixtures import Participant, beat2_arrays, write_folder, write_shard
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.cli.main import main
from dyadbot.corpus.dataset import LoadReport, iter_clips
from dyadbot.data import ConvertSpec, convert_seamless, gaps, speaking
from dyadbot.data import summary as S
from dyadbot.data.pairs import parse_file_id
from dyadbot.motion import DyadMotion

A = "V00_S0809_I00000582_P0947"
B = "V00_S0809_I00000582_P0948A"  # participant ids may end in a letter
INTERACTION = "V00_S0809_I00000582"

# SMPL-H's 52 joints in its own order (vchoutas/smplx joint_names.SMPLH_JOINT_NAMES), written out
# here so that the mapping is checked against the names, not against dyadbot's own index list.
_FINGERS = [f"{f}{k}" for f in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3)]
SMPLH_NAMES = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
               "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
               "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
               "left_wrist", "right_wrist", *[f"left_{f}" for f in _FINGERS], *[f"right_{f}" for f in _FINGERS]]


def spec(src, out, **kw) -> ConvertSpec:
    defaults = {"min_seconds": 3.0, "max_clip_seconds": 60.0}
    return ConvertSpec(tuple(Path(s) for s in (src if isinstance(src, list) else [src])), Path(out),
                       **{**defaults, **kw})


def convert(*args, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary, info = convert_seamless(spec(*args, **kw))
    return summary, info, [str(w.message) for w in caught]


def clips(out: Path) -> list:
    report = LoadReport()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the training reader must not skip anything we wrote
        found = list(iter_clips(out, report=report))
    assert report.skipped == 0, report.reasons
    return found


def tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and ".dyadbot-data" not in p.parts}


# --- ids and pairs ----------------------------------------------------------------------------

def test_file_ids_keep_letter_suffixes_and_refuse_other_names():
    fid = parse_file_id("V00_S0700_I00000576_P0844A")
    assert (fid.interaction, fid.participant, fid.text) == ("V00_S0700_I00000576", "P0844A",
                                                             "V00_S0700_I00000576_P0844A")
    for bad in ("2_scott_0_1_1", "V00_S0700_I00000576", "V00_S07_I1_Px", "xV00_S0_I0_P0"):
        assert parse_file_id(bad) is None


def test_a_pair_in_a_plain_folder_becomes_clips_the_training_reader_loads(tmp_path):
    src = write_folder(tmp_path / "improvised" / "dev" / "0003" / "0000",
                       [Participant(A, 450, 1), Participant(B, 451, 2, vad=[(4.5, 7.0), (10.0, 14.0)])])
    summary, info, notes = convert(tmp_path / "improvised", tmp_path / "out", max_clip_seconds=8.0)
    assert notes == []
    [unit] = summary.units
    assert unit.key == INTERACTION and unit.written == 2 and unit.seconds == pytest.approx(451 / 30)
    loaded = clips(tmp_path / "out")
    assert [c.name for c in loaded] == [f"seamless-{INTERACTION}-000", f"seamless-{INTERACTION}-001"]
    assert sum(c.motion.n_frames for c in loaded) == 450  # the tail frame of B is trimmed
    for c in loaded:
        assert c.motion.n_people == 2 and c.motion.names == (A, B) and c.motion.fps == 30
        assert c.audio.shape == (2, int(round(c.motion.n_frames * 16000 / 30))) and c.sr == 16000
        info_clip = json.loads((c.folder / "clip.json").read_text())
        assert info_clip["roles"] == ["dyad"] and info_clip["streams"] == {"body": True, "hands": True,
                                                                             "face": False}
        assert (info_clip["label"], info_clip["split"]) == ("improvised", "dev")
        assert not c.motion.expressions.any()  # Imitator's expression code is left out
    # words: shifted to clip time, untimed words left out
    second = loaded[1]
    t0 = json.loads((second.folder / "clip.json").read_text())["start_seconds"]
    whole = [w for seg in json.loads((src / f"{A}.json").read_text())["metadata:transcript"] for w in seg["words"]
             if w["start"] is not None and w["start"] >= t0 and w["end"] <= t0 + second.duration]
    assert [(w.text, w.start) for w in second.words[0]] == [(w["word"], round(w["start"] - t0, 4)) for w in whole]
    data = json.loads(info.read_text())
    assert data["run"]["clips"] == data["folder"]["clips"] == 2 and "expressions" in data["decisions"]
    assert data["run"]["figures"]["untimed_words"] == 4


def test_smplh_maps_onto_the_smplx_layout_joint_by_joint(tmp_path):
    p = Participant(A, 200, 3)
    write_folder(tmp_path / "src", [p, Participant(B, 200, 4)])
    convert(tmp_path / "src", tmp_path / "out", centre_head=False)
    [clip] = clips(tmp_path / "out")
    got = L.as_joint_rotvecs(clip.motion.poses[0])
    arr = p.arrays()
    smplh = np.concatenate([arr["smplh:global_orient"][:, None], arr["smplh:body_pose"],
                            arr["smplh:left_hand_pose"], arr["smplh:right_hand_pose"]], axis=1)  # (T, 52, 3)
    assert len(L.SMPLH_TO_SMPLX) == len(SMPLH_NAMES) == 52
    lower = {L.JOINT_NAMES[j] for j in L.LOWER_BODY}
    for i, name in enumerate(SMPLH_NAMES):
        j = L.joint_index(name)
        assert L.SMPLH_TO_SMPLX[i] == j, name
        if name == "pelvis":  # [pi, 0, 0] in camera coordinates = upright, facing +z
            np.testing.assert_allclose(got[:, j], 0.0, atol=1e-5)
        elif name in lower:
            assert not got[:, j].any(), f"{name} should be at rest"
        else:
            np.testing.assert_allclose(got[:, j], smplh[:, i], atol=1e-6, err_msg=name)
    for name in ("jaw", "left_eye", "right_eye"):  # SMPL-H has none of them
        assert not got[:, L.joint_index(name)].any()
    assert not clip.motion.trans.any() and not clip.motion.betas.any()


def test_root_is_turned_to_face_forward_and_head_offset_removed(tmp_path, monkeypatch):
    yaw = Rotation.from_rotvec([0, 0.6, 0])  # the camera is 0.6 rad off the partner's line
    orig = Participant.arrays

    def turned(self):
        arr = orig(self)
        wobble = Rotation.from_rotvec(np.c_[np.zeros(self.frames), 0.1 * np.sin(np.arange(self.frames) / 9),
                                            np.zeros(self.frames)])
        cam = (yaw * wobble * Rotation.from_rotvec([np.pi, 0, 0])).as_rotvec()  # camera frame: upright = pi about x
        arr["smplh:global_orient"] = cam.astype(np.float32)
        arr["smplh:body_pose"][:, 11] += np.float32([0.3, 0.2, 0.0])  # a constant neck offset
        return arr

    monkeypatch.setattr(Participant, "arrays", turned)
    write_folder(tmp_path / "src", [Participant(A, 200, 5), Participant(B, 200, 6)])
    convert(tmp_path / "src", tmp_path / "out")
    [clip] = clips(tmp_path / "out")
    root = Rotation.from_rotvec(clip.motion.poses[0][:, L.pose_columns(L.GLOBAL)])
    fwd = root.apply(L.FORWARD)
    assert abs(np.arctan2(fwd[:, 0].sum(), fwd[:, 2].sum())) < 1e-6  # mean heading is +z
    assert np.ptp(np.arctan2(fwd[:, 0], fwd[:, 2])) > 0.15  # the wobble itself is kept
    neck = Rotation.from_rotvec(clip.motion.poses[0][:, L.pose_columns((L.joint_index("neck"),))])
    assert neck.mean().magnitude() < 1e-6


# --- validity ---------------------------------------------------------------------------------

def test_short_gaps_are_slerped_long_gaps_cut_short_pieces_dropped(tmp_path):
    # A: gap of 10 frames (bridged) at 100..110, gap of 60 (cut) at 300..360, invalid start 0..5
    a = Participant(A, 600, 7, invalid=[(0, 5), (100, 110), (300, 360)])
    b = Participant(B, 600, 8, invalid=[(420, 500)])  # leaves 360..420 (2 s < 3 s: dropped)
    write_folder(tmp_path / "src", [a, b])
    summary, _, _ = convert(tmp_path / "src", tmp_path / "out", centre_head=False)
    loaded = clips(tmp_path / "out")
    spans = [(json.loads((c.folder / "clip.json").read_text())["start_frame"], c.motion.n_frames) for c in loaded]
    assert spans == [(5, 295), (500, 100)]
    drops = {d.reason: d.seconds for d in summary.units[0].drops}
    assert drops[S.INVALID] == pytest.approx((5 + 60 + 80) / 30)
    assert drops[S.TOO_SHORT] == pytest.approx(60 / 30)
    assert summary.units[0].figures["bridged_frames"] == 10
    # a bridged frame is the slerp of the last valid frame before and the first one after
    arr = a.arrays()
    poses = loaded[0].motion.poses[0]  # clip starts at frame 5
    k = L.joint_index("left_elbow")
    r0 = Rotation.from_rotvec(arr["smplh:body_pose"][99, k - 1].astype(np.float64))
    r1 = Rotation.from_rotvec(arr["smplh:body_pose"][110, k - 1].astype(np.float64))
    from scipy.spatial.transform import Slerp

    want = Slerp([99, 110], Rotation.concatenate([r0, r1]))(np.arange(100, 110)).as_rotvec()
    np.testing.assert_allclose(poses[100 - 5:110 - 5, L.pose_columns((k,))], want, atol=1e-5)


def test_gap_and_split_rules_directly():
    valid = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    assert gaps.runs(valid) == [(1, 3), (5, 6), (7, 10)]
    poses = np.zeros((10, L.POSE_DIM))
    poses[:, 3] = np.arange(10) / 10
    out, ok, n = gaps.bridge(poses, valid, max_gap=2)
    assert n == 3 and ok.tolist() == [False] + [True] * 9  # the edge gap stays invalid
    np.testing.assert_allclose(out[3:5, 3], [0.2 + 0.3 / 3, 0.2 + 0.6 / 3])
    quiet = np.zeros(1000, bool)
    quiet[480] = True
    assert gaps.split_piece(0, 1000, 600, 100, quiet) == [(0, 480), (480, 1000)]  # moved to quiet
    assert gaps.split_piece(0, 1000, 600, 100, np.zeros(1000, bool)) == [(0, 500), (500, 1000)]
    assert gaps.split_piece(0, 500, 600, 100, quiet) == [(0, 500)]


def test_backchannels_are_not_speaking():
    partner = np.array([[0.0, 5.0]])
    own = np.array([[1.0, 1.5], [6.0, 6.4], [7.0, 9.0]])
    from dyadbot.audio import Word

    runs = speaking.floor_runs(own, partner, (Word("mm-hm", 6.0, 6.4),), speaking.VAD_MERGE_GAP_S)
    assert runs.tolist() == [[7.0, 9.0]]  # 1.0-1.5 inside the partner's turn, 6.0-6.4 a filler
    flags = speaking.flags(runs, 300)
    assert flags[210:270].all() and not flags[:210].any() and not flags[270:].any()


# --- audio ------------------------------------------------------------------------------------

@pytest.mark.parametrize("subtype", ["PCM_16", "FLOAT"])
def test_48k_audio_becomes_one_16k_channel_per_person(tmp_path, subtype):
    write_folder(tmp_path / "src", [Participant(A, 150, 1, wav_subtype=subtype, vad=[(0.0, 5.0)]),
                                    Participant(B, 150, 3, wav_subtype=subtype, vad=[(0.0, 5.0)])])
    convert(tmp_path / "src", tmp_path / "out")
    [clip] = clips(tmp_path / "out")
    data, sr = sf.read(clip.folder / "audio.wav")
    assert sr == 16000 and data.shape == (80000, 2) and sf.info(clip.folder / "audio.wav").subtype == "PCM_16"
    for ch, hz in ((0, 220), (1, 300)):  # Participant tones: 180 + 40 * seed
        spectrum = np.abs(np.fft.rfft(data[:, ch]))
        assert abs(np.argmax(spectrum) * 16000 / len(data) - hz) < 1.0


# --- shards -----------------------------------------------------------------------------------

def test_tar_shards_pairs_across_shards_and_bad_members_are_single_lines(tmp_path, capsys):
    root = tmp_path / "hf" / "naturalistic" / "train" / "0001"
    good_c = Participant("V01_S0002_I00000010_P0001", 200, 3)
    d = Participant("V01_S0002_I00000011_P0003", 200, 4)
    e = Participant("V01_S0002_I00000011_P0004", 200, 5)
    write_shard(root / "0000.tar", [Participant(A, 200, 1), good_c])
    write_shard(root / "0001.tar", [Participant(B, 200, 2), d, Participant("V01_S0002_I00000010_P0002", 200, 6)],
                corrupt={f"{d.file_id}.json": b"{not json"})
    write_shard(root / "0002.tar", [e])
    write_shard(root / "0003.tar", [Participant("V02_S0003_I00000012_P0005", 200, 7)],
                corrupt={"V02_S0003_I00000012_P0005.npz": b"PK\x03\x04 this is not a zip"})
    full = write_shard(tmp_path / "t.tar", [Participant("V03_S0004_I00000013_P0006", 200, 8)]).read_bytes()
    (root / "0004.tar").write_bytes(full[:1800])  # cut short inside the first member
    import io
    import tarfile

    with tarfile.open(root / "0005.tar", "w") as tar:  # a BEAT2 file among the shards
        buf = io.BytesIO()
        np.savez(buf, **beat2_arrays(20))
        info = tarfile.TarInfo("2_scott_0_1_1.npz")
        info.size = len(buf.getvalue())
        tar.addfile(info, io.BytesIO(buf.getvalue()))
    # a Seamless-named npz from another dataset
    (root / "0006").mkdir()
    np.savez(root / "0006" / "V04_S0005_I00000014_P0007.npz", **beat2_arrays(20))
    (root / "0006" / "V04_S0005_I00000014_P0007.wav").write_bytes(Participant(A, 20).wav_bytes())
    (root / "0006" / "V04_S0005_I00000014_P0007.json").write_bytes(b"{}")
    rc = main(["data", "seamless", str(tmp_path / "hf"), "-o", str(tmp_path / "out"), "-q", "--min-seconds", "3"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    notes = [ln for ln in captured.err.splitlines() if ln]
    assert all(ln.startswith("note: ") for ln in notes), notes
    assert "Traceback" not in captured.err
    text = "\n".join(notes)
    assert "V01_S0002_I00000011_P0003.json: the .json is not readable JSON" in text
    assert "V01_S0002_I00000011_P0004 has no usable partner" in text
    assert "V02_S0003_I00000012_P0005.npz: not a readable .npz archive" in text
    assert "0004.tar: cut short" in text and "the rest of this shard is skipped" in text
    assert "member 2_scott_0_1_1.npz is not a Seamless participant" in text
    assert "V04_S0005_I00000014_P0007.npz: not a Seamless participant .npz" in text
    assert len(notes) == 6, notes  # one line per bad item, nothing else
    names = [c.name for c in clips(tmp_path / "out")]
    assert names == [f"seamless-{INTERACTION}-000", "seamless-V01_S0002_I00000010-000"]  # both across shards
    out = captured.out
    assert "2 clip(s): 2 written now" in out and S.PARTNER_UNUSABLE in out and "truncated tar shard" in out
    assert not list((tmp_path / "out").glob(".*.partial"))


# --- resuming, parallel runs --------------------------------------------------------------------

def test_a_rerun_writes_nothing_new_and_a_lost_clip_is_rewritten(tmp_path):
    write_shard(tmp_path / "src" / "0000.tar", [Participant(A, 400, 1), Participant(B, 400, 2)])
    first, _, _ = convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    before = {p: (p.stat().st_mtime_ns, p.stat().st_ino) for p in (tmp_path / "out").rglob("*") if p.is_file()}
    again, _, _ = convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    assert sum(u.written for u in again.units) == 0 and sum(u.already for u in again.units) == 2
    assert again.lines()[1:] == first.lines()[1:]  # the same totals
    after = {p: (p.stat().st_mtime_ns, p.stat().st_ino) for p in (tmp_path / "out").rglob("*") if p.is_file()
             if p.name != "data-seamless.json" and ".dyadbot-data" not in p.parts}
    assert after == {p: v for p, v in before.items() if p in after} and len(after) == 8
    import shutil
    import tarfile

    def no_tar(*a, **k):
        raise AssertionError("an unchanged, fully read shard must not be opened again")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tarfile, "open", no_tar)
        replayed, _, _ = convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    assert replayed.lines() == again.lines()
    shutil.rmtree(tmp_path / "out" / f"seamless-{INTERACTION}-001")
    third, _, _ = convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    assert (sum(u.written for u in third.units), sum(u.already for u in third.units)) == (1, 1)
    assert len(clips(tmp_path / "out")) == 2


def test_resuming_with_other_settings_is_refused(tmp_path, capsys):
    write_folder(tmp_path / "src", [Participant(A, 200, 1), Participant(B, 200, 2)])
    args = ["data", "seamless", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "-q", "--min-seconds", "3"]
    assert main(args) == 0
    capsys.readouterr()
    assert main([*args, "--max-gap", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "max_gap_seconds 0.5 -> 1.0" in err[0]


def test_a_partner_that_comes_with_a_later_run_is_paired(tmp_path):
    write_shard(tmp_path / "a" / "0000.tar", [Participant(A, 200, 1)])
    write_shard(tmp_path / "b" / "0001.tar", [Participant(B, 200, 2)])
    first, info, notes = convert(tmp_path / "a", tmp_path / "out")
    assert info is None and [d.reason for d in first.units[0].drops] == [S.PARTNER_MISSING]
    assert "kept pending for a later run" in notes[0] and not clips(tmp_path / "out")
    write_folder(tmp_path / "c", [Participant("V00_S0001_I00000009_P0001", 150, 3),
                                  Participant("V00_S0001_I00000009_P0002", 150, 4)])
    second, info, notes = convert([tmp_path / "b", tmp_path / "c"], tmp_path / "out")
    assert notes == [] and [u.written for u in second.units] == [1, 1] and info is not None
    third, info, _ = convert(tmp_path / "c", tmp_path / "out")  # a run over one source only
    data = json.loads(info.read_text())
    assert data["run"]["clips"] == 1 and data["folder"]["clips"] == 2 and len(data["clips"]) == 2
    assert not any((tmp_path / "out" / ".dyadbot-data" / "seamless" / "pending").rglob("*.npz"))


@pytest.mark.slow  # two spawned workers import numpy, scipy and librosa: about 10 s on a busy machine
def test_jobs_2_writes_the_same_bytes_as_jobs_1(tmp_path):
    write_shard(tmp_path / "src" / "0000.tar", [Participant(A, 300, 1, invalid=[(50, 56)]),
                                                 Participant("V00_S0001_I00000002_P0001", 200, 3)])
    write_shard(tmp_path / "src" / "0001.tar", [Participant(B, 300, 2),
                                                 Participant("V00_S0001_I00000002_P0002", 200, 4)])
    for jobs in (1, 2):
        rc = main(["data", "seamless", str(tmp_path / "src"), "-o", str(tmp_path / f"out{jobs}"), "-q",
                   "--jobs", str(jobs), "--min-seconds", "3", "--max-clip-seconds", "6"])
        assert rc == 0
    one, two = tree(tmp_path / "out1"), tree(tmp_path / "out2")
    assert len(one) == 1 + 4 * 4 and one == two  # 10 s and 6.7 s, both split in two


# --- bad input --------------------------------------------------------------------------------

def test_lengths_that_disagree_and_crowded_interactions_are_skipped(tmp_path):
    write_folder(tmp_path / "src", [
        Participant(A, 300, 1), Participant(B, 330, 2),  # 1 s apart: the pair is skipped
        Participant("V00_S0001_I00000003_P0001", 200, 3, audio_seconds=8.0),  # audio 1.3 s too long
        Participant("V00_S0001_I00000003_P0002", 200, 4),
        *[Participant(f"V00_S0001_I00000004_P000{k}", 200, k) for k in range(3)],  # three people
        Participant("V00_S0001_I00000005_P0001", 200, 5), Participant("V00_S0001_I00000005_P0002", 200, 6),
    ])
    summary, info, notes = convert(tmp_path / "src", tmp_path / "out")
    reasons = summary.dropped()
    assert reasons[S.LENGTHS_DIFFER][0] == 1 and reasons[S.CROWDED][0] == 1
    assert reasons[S.PARTNER_UNUSABLE][0] == 1 and reasons["parts do not match"][0] == 1
    assert any("audio 8.00 s and motion 6.67 s" in n for n in notes)
    assert len(notes) == 4 and [c.name for c in clips(tmp_path / "out")] == ["seamless-V00_S0001_I00000005-000"]


def test_nothing_usable_is_exit_2_with_one_error_line_and_no_clip(tmp_path, capsys):
    write_folder(tmp_path / "src", [Participant(A, 200, 1)])
    (tmp_path / "src" / "2_scott_0_1_1.npz").write_bytes(b"x")
    rc = main(["data", "seamless", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "Traceback" not in "\n".join(err)
    assert [ln.split(":")[0] for ln in err] == ["note", "note", "error"]
    assert "nothing usable" in err[-1]
    assert not [p for p in (tmp_path / "out").iterdir() if not p.name.startswith(".")]


def test_bad_arguments_are_one_line(tmp_path, capsys):
    write_folder(tmp_path / "src", [Participant(A, 200, 1)])
    for extra in (["--jobs", "0"], ["--max-clip-seconds", "5"], ["--min-seconds", "x"]):
        rc = main(["data", "seamless", str(tmp_path / "src"), "-o", str(tmp_path / "out"), "-q", *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("error:")
    rc = main(["data", "seamless", str(tmp_path / "nope"), "-o", str(tmp_path / "out"), "-q"])
    assert rc == 2 and "no such file or folder" in capsys.readouterr().err


def test_written_motion_loads_as_dyadmotion(tmp_path):
    write_folder(tmp_path / "src", [Participant(A, 200, 1), Participant(B, 200, 2)])
    convert(tmp_path / "src", tmp_path / "out")
    m = DyadMotion.load(tmp_path / "out" / f"seamless-{INTERACTION}-000" / "motion.npz")
    assert m.n_people == 2 and m.source.startswith(f"seamless:{INTERACTION} 0.000-")


def test_a_run_killed_mid_clip_leaves_no_partial_clip_and_the_next_run_finishes(tmp_path, monkeypatch):
    write_folder(tmp_path / "src", [Participant(A, 400, 1), Participant(B, 400, 2)])
    real_save = DyadMotion.save
    calls = []

    def dying_save(self, path):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as Ctrl-C while the second clip's motion is written
        real_save(self, path)

    monkeypatch.setattr(DyadMotion, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [f"seamless-{INTERACTION}-000"]
    assert not list(out.glob(".*.partial"))
    monkeypatch.setattr(DyadMotion, "save", real_save)
    summary, info, _ = convert(tmp_path / "src", tmp_path / "out", max_clip_seconds=7.0)
    assert (summary.units[0].written, summary.units[0].already) == (1, 1) and len(clips(out)) == 2
