"""Motion importers: each format lands on the right SMPL-X joints, every bad file is one
MotionFormatError line, and a pickle can never run code."""

from __future__ import annotations

import io
import os
import pickle
import struct
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from beat2_data import BEAT2_NPZ
from importer_fixtures import T, rand, show_clip, write_beat2, write_pickle
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.errors import InputError, MotionFormatError
from dyadbot.importers import HandBasis, ImportNote, load_motion, safe_pickle
from dyadbot.mirror import mirror_motion, mirror_poses, mirror_trans
from dyadbot.motion import DyadMotion

BEAT2_CLIP = BEAT2_NPZ


def cols(*names: str) -> np.ndarray:
    return L.pose_columns([L.joint_index(n) for n in names])


def root_angle(m: DyadMotion) -> np.ndarray:
    """Rotation angle of the root in every frame."""
    return Rotation.from_rotvec(m.poses[0][:, L.pose_columns(L.GLOBAL)]).magnitude()


# --- BEAT2 ---------------------------------------------------------------------------------
@pytest.mark.beat2
def test_real_beat2_clip_keeps_its_poses_and_rate():
    """Uses the real BEAT2 clip in /work/shared/data/beat2_scott (skipped when absent)."""
    if not BEAT2_CLIP.is_file():
        pytest.skip("BEAT2 clip not present")
    m = load_motion(BEAT2_CLIP)
    with np.load(BEAT2_CLIP, allow_pickle=False) as z:
        np.testing.assert_allclose(m.poses[0], z["poses"], atol=1e-6)
        np.testing.assert_allclose(m.trans[0], z["trans"], atol=1e-6)
    assert (m.fps, m.n_people, m.expressions.shape[2], m.betas.shape[1]) == (30.0, 1, 100, 300)
    assert m.source.startswith("beat2:")


def test_beat2_arrays_are_taken_as_they_are(tmp_path):
    p = write_beat2(tmp_path / "clip.npz")
    m = load_motion(p)
    with np.load(p) as z:
        np.testing.assert_allclose(m.poses[0], z["poses"], atol=1e-7)
        np.testing.assert_allclose(m.expressions[0], z["expressions"])
    assert m.fps == 30.0 and m.names == ("clip",)


def test_given_fps_overrides_the_stored_rate_with_a_note(tmp_path):
    p = write_beat2(tmp_path / "clip.npz")
    with pytest.warns(ImportNote, match="says 30 fps"):
        assert load_motion(p, fps=25).fps == 25.0


# --- AMASS ---------------------------------------------------------------------------------
def test_amass_smplh_hands_land_on_smplx_hands_and_face_stays_zero(tmp_path):
    smplh = rand(T, 156)
    smplh[:, :3] = 0.0  # root at rest in AMASS's z-up world
    np.savez(tmp_path / "walk.npz", poses=smplh, trans=np.tile([1.0, 2.0, 3.0], (T, 1)),
             betas=rand(16), mocap_framerate=np.float64(120), gender=np.array("male"))
    m = load_motion(tmp_path / "walk.npz")
    poses = m.poses[0]
    np.testing.assert_allclose(poses[:, L.pose_columns(L.HANDS)], smplh[:, 66:156])
    np.testing.assert_allclose(poses[:, L.pose_columns(L.BODY)], smplh[:, 3:66])
    assert not poses[:, L.pose_columns(L.FACE)].any()
    # z-up world turned y-up: the root becomes -90 degrees about x, translation (x, z, -y).
    np.testing.assert_allclose(poses[:, :3], np.tile([-np.pi / 2, 0, 0], (T, 1)), atol=1e-12)
    np.testing.assert_allclose(m.trans[0], np.tile([1.0, 3.0, -2.0], (T, 1)), atol=1e-12)
    assert m.fps == 120.0 and m.expressions.shape == (1, T, 10) and not m.expressions.any()


def test_amass_smplx_poses_and_other_rate_key(tmp_path):
    poses = rand(T, 165)
    np.savez(tmp_path / "x.npz", poses=poses, trans=rand(T, 3), betas=rand(10),
             mocap_frame_rate=np.float64(60))
    m = load_motion(tmp_path / "x.npz")
    np.testing.assert_allclose(m.poses[0][:, 3:], poses[:, 3:])
    assert m.fps == 60.0 and m.source.startswith("amass:")


# --- TalkSHOW .npy ---------------------------------------------------------------------------
def test_talkshow_npy_parts_land_on_their_smplx_joints(tmp_path):
    rows = np.zeros((T, 265))
    rows[:, 0:3] = 0.1                      # jaw
    rows[:, 3:6], rows[:, 6:9] = 0.2, 0.3   # left eye, right eye
    rows[:, 9:12] = [np.pi, 0.0, 0.0]       # root, facing the camera
    rows[:, 12:15] = [0.4, 0.5, 0.6]        # first body joint: left hip
    rows[:, 72:75] = [0.7, 0.8, 0.9]        # last body joint: right wrist
    rows[:, 75:78] = 1.1                    # first left-hand joint
    rows[:, 162:165] = 1.2                  # last right-hand joint
    rows[:, 165:265] = np.arange(100)       # expression
    np.save(tmp_path / "gen.npy", rows)
    m = load_motion(tmp_path / "gen.npy")
    p = m.poses[0]
    np.testing.assert_allclose(p[:, cols("jaw")], 0.1)
    np.testing.assert_allclose(p[:, cols("left_eye")], 0.2)
    np.testing.assert_allclose(p[:, cols("right_eye")], 0.3)
    np.testing.assert_allclose(p[:, cols("left_hip")], np.tile([0.4, 0.5, 0.6], (T, 1)))
    np.testing.assert_allclose(p[:, cols("right_wrist")], np.tile([0.7, 0.8, 0.9], (T, 1)))
    np.testing.assert_allclose(p[:, cols("left_index1")], 1.1)
    np.testing.assert_allclose(p[:, cols("right_thumb3")], 1.2)
    np.testing.assert_allclose(m.expressions[0], np.tile(np.arange(100.0), (T, 1)))
    np.testing.assert_allclose(root_angle(m), 0.0, atol=1e-9)  # camera frame turned upright
    assert m.fps == 30.0 and m.source == "talkshow:gen.npy"


def test_talkshow_npy_hand_mean_is_added_with_a_basis(tmp_path):
    np.save(tmp_path / "gen.npy", np.zeros((T, 265)))
    basis = HandBasis(np.eye(45), np.eye(45), np.full(45, 0.1), np.full(45, -0.1))
    p = load_motion(tmp_path / "gen.npy", hand_basis=basis).poses[0]
    np.testing.assert_allclose(p[:, L.pose_columns(L.LEFT_HAND)], 0.1)
    np.testing.assert_allclose(p[:, L.pose_columns(L.RIGHT_HAND)], -0.1)


# --- SHOW .pkl -------------------------------------------------------------------------------
def test_show_pickle_lands_on_smplx_joints_and_hands_rest_with_a_note(tmp_path):
    clip = show_clip()
    p = write_pickle(tmp_path / "seq.pkl", clip)
    with pytest.warns(ImportNote, match="hands are left at rest"):
        m = load_motion(p)
    poses = m.poses[0]
    np.testing.assert_allclose(poses[:, L.pose_columns(L.BODY)], clip["body_pose_axis"].reshape(T, 63))
    np.testing.assert_allclose(poses[:, cols("jaw")], clip["jaw_pose"])
    np.testing.assert_allclose(poses[:, cols("left_eye")], clip["leye_pose"])
    np.testing.assert_allclose(poses[:, cols("right_eye")], clip["reye_pose"])
    assert not poses[:, L.pose_columns(L.HANDS)].any()
    np.testing.assert_allclose(root_angle(m), 0.0, atol=1e-9)
    np.testing.assert_allclose(m.trans[0], clip["transl"] * [1, -1, -1])  # camera y down, z away
    np.testing.assert_allclose(m.expressions[0], clip["expression"])
    assert m.fps == 30.0 and m.betas.shape == (1, 300)


def test_show_pca_hands_are_decoded_with_a_basis(tmp_path):
    comps = rand(45, 45)
    basis = HandBasis(comps, 2 * comps, np.full(45, 0.1), np.zeros(45))
    clip = show_clip()
    m = load_motion(write_pickle(tmp_path / "seq.pkl", clip), hand_basis=basis)
    np.testing.assert_allclose(m.poses[0][:, L.pose_columns(L.LEFT_HAND)],
                               clip["left_hand_pose"] @ comps[:12] + 0.1)
    np.testing.assert_allclose(m.poses[0][:, L.pose_columns(L.RIGHT_HAND)],
                               clip["right_hand_pose"] @ (2 * comps[:12]))


def test_hand_basis_reads_only_the_hand_arrays_of_a_model_file(tmp_path):
    np.savez(tmp_path / "SMPLX_NEUTRAL.npz", hands_componentsl=np.eye(45), hands_componentsr=-np.eye(45),
             hands_meanl=np.ones(45), hands_meanr=np.zeros(45), f=np.zeros((3, 3), np.int32),
             kintree=np.array([{"not": "read"}], dtype=object))
    basis = HandBasis.from_smplx_model(tmp_path / "SMPLX_NEUTRAL.npz")
    np.testing.assert_allclose(basis.absolute("right", np.ones((2, 12))), -np.eye(45)[:12].sum(0)[None].repeat(2, 0))
    with pytest.raises(MotionFormatError, match="not a SMPL-X model file"):
        HandBasis.from_smplx_model(write_beat2(tmp_path / "clip.npz"))


def test_show_file_with_several_clips_uses_the_first(tmp_path):
    first, second = (show_clip(left_hand_pose=rand(T, 45), right_hand_pose=rand(T, 45)) for _ in "ab")
    p = write_pickle(tmp_path / "many.pkl", [first, second])
    with pytest.warns(ImportNote, match="holds 2 clips; using the first"):
        m = load_motion(p, fps=25)
    np.testing.assert_allclose(m.poses[0][:, L.pose_columns(L.BODY)], first["body_pose_axis"].reshape(T, 63))
    assert m.fps == 25.0


def test_dyadmotion_round_trips(tmp_path):
    m = DyadMotion.single(30, rand(T, 165), rand(T, 50), rand(T, 3), rand(10), name="ann")
    m.save(tmp_path / "m.npz")
    back = load_motion(tmp_path / "m.npz")
    np.testing.assert_allclose(back.poses, m.poses, atol=1e-6)
    assert back.names == ("ann",) and back.expressions.shape == (1, T, 50)


# --- torch tensors, read without torch -------------------------------------------------------
@pytest.fixture(scope="module")
def torch():
    return pytest.importorskip("torch", exc_type=ImportError)  # absent or unusable: skip


def _writers(torch) -> dict[str, Callable[[object], bytes]]:
    def save(obj, zip_format):
        buf = io.BytesIO()
        torch.save(obj, buf, _use_new_zipfile_serialization=zip_format)
        return buf.getvalue()

    return {
        "pickle-protocol-2": lambda obj: pickle.dumps(obj, protocol=2),
        "pickle-default": pickle.dumps,
        "torch.save-zip": lambda obj: save(obj, True),
        "torch.save-legacy": lambda obj: save(obj, False),
    }


@pytest.mark.parametrize("writer", ["pickle-protocol-2", "pickle-default", "torch.save-zip", "torch.save-legacy"])
def test_torch_tensors_become_equal_numpy_arrays(torch, writer):
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6)
    tensors = {
        "transposed": base.T, "row": base[2], "double": torch.linspace(-1, 1, 7, dtype=torch.float64),
        "bf16": torch.tensor([1.5, -2.0, 3.25], dtype=torch.bfloat16),
        "long": torch.arange(5), "param": torch.nn.Parameter(torch.ones(2, 3)),
        "uint16": torch.ones(3, dtype=torch.uint16) * 7,
    }
    got = safe_pickle.loads(_writers(torch)[writer](tensors), writer)
    for key, t in tensors.items():
        want = t.detach().float().numpy() if key == "bf16" else t.detach().numpy()
        np.testing.assert_array_equal(got[key], want, err_msg=key)
        assert got[key].shape == tuple(t.shape)


def test_show_clip_of_torch_tensors_matches_the_numpy_one(torch, tmp_path):
    clip = show_clip()
    as_tensors = {k: torch.from_numpy(np.asarray(v, dtype=np.float32)) if isinstance(v, np.ndarray) else v
                  for k, v in clip.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImportNote)
        a = load_motion(write_pickle(tmp_path / "np.pkl", {k: np.asarray(v, dtype=np.float32)
                                                           if isinstance(v, np.ndarray) else v
                                                           for k, v in clip.items()}))
        b = load_motion(write_pickle(tmp_path / "torch.pkl", as_tensors))
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.expressions, b.expressions)


# --- pickles never run code ------------------------------------------------------------------
class _Evil:
    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _as_torch_storage_blob(inner: bytes) -> bytes:
    """A pickle calling torch.storage._load_from_bytes on a legacy torch.save stream whose main
    pickle is `inner` (written by hand: no torch needed)."""
    blob = b"".join(pickle.dumps(x, protocol=2) for x in (0x1950A86A20F9469CFC6C, 1001, {"little_endian": True}))
    blob += inner
    return (b"\x80\x03ctorch.storage\n_load_from_bytes\nB" + struct.pack("<I", len(blob)) + blob
            + b"\x85R.")


def _malicious(marker: Path) -> dict[str, bytes]:
    import builtins

    cmd = f"touch {marker}"
    system = pickle.dumps({"poses": _Evil(os.system, (cmd,))})
    return {
        "os.system": b"cos\nsystem\n(V" + cmd.encode() + b"\ntR.",
        "posix.system": system,
        "builtins.eval": pickle.dumps(_Evil(builtins.eval, (f"open({str(marker)!r}, 'w')",))),
        "builtins.exec": pickle.dumps(_Evil(builtins.exec, (f"open({str(marker)!r}, 'w')",))),
        "inside a torch storage": _as_torch_storage_blob(system),
    }


@pytest.mark.parametrize("attack", ["os.system", "posix.system", "builtins.eval", "builtins.exec",
                                    "inside a torch storage"])
def test_malicious_pickle_runs_nothing(tmp_path, attack):
    marker = tmp_path / "pwned"
    path = tmp_path / "clip.pkl"
    path.write_bytes(_malicious(marker)[attack])
    with pytest.raises(MotionFormatError, match="which dyadbot never runs") as err:
        load_motion(path)
    assert not marker.exists()
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    if attack in ("os.system", "builtins.eval"):
        assert f"wants to load {attack}," in str(err.value)


def test_the_same_pickle_does_run_code_with_plain_pickle(tmp_path):
    """Guards the test above: the payload is live, so refusing it is what keeps the file absent."""
    marker = tmp_path / "pwned"
    pickle.loads(_malicious(marker)["os.system"])
    assert marker.exists()


def test_malicious_torch_zip_runs_nothing(tmp_path):
    import zipfile

    marker = tmp_path / "pwned"
    path = tmp_path / "model.pt"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps(_Evil(os.system, (f"touch {marker}",))))
    with pytest.raises(MotionFormatError, match="never runs"):
        load_motion(path)
    assert not marker.exists()


# --- every bad input is one MotionFormatError line ------------------------------------------
def _truncated(path: Path) -> Path:
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    return path


BAD: dict[str, Callable[[Path], Path]] = {
    "missing npz": lambda d: d / "nope.npz",
    "missing pkl": lambda d: d / "nope.pkl",
    "missing npy": lambda d: d / "nope.npy",
    "directory": lambda d: (d / "folder.npz").mkdir() or d / "folder.npz",
    "empty npz": lambda d: (d / "e.npz").touch() or d / "e.npz",
    "empty pkl": lambda d: (d / "e.pkl").touch() or d / "e.pkl",
    "empty npy": lambda d: (d / "e.npy").touch() or d / "e.npy",
    "truncated npz": lambda d: _truncated(write_beat2(d / "t.npz")),
    "truncated pkl": lambda d: _truncated(write_pickle(d / "t.pkl", show_clip())),
    "truncated npy": lambda d: (np.save(d / "t.npy", rand(T, 265)), _truncated(d / "t.npy"))[1],
    "wrong pose width": lambda d: write_beat2(d / "w.npz", poses=rand(T, 160)),
    "wrong amass width": lambda d: (np.savez(d / "w.npz", poses=rand(T, 150), trans=rand(T, 3),
                                             mocap_framerate=60.0), d / "w.npz")[1],
    "wrong npy width": lambda d: (np.save(d / "w.npy", rand(T, 200)), d / "w.npy")[1],
    "wrong show body": lambda d: write_pickle(d / "w.pkl", show_clip(body_pose_axis=rand(T, 20, 3))),
    "frames disagree": lambda d: write_beat2(d / "f.npz", trans=rand(T - 1, 3)),
    "one frame": lambda d: write_beat2(d / "o.npz", poses=rand(1, 165), expressions=rand(1, 100),
                                       trans=rand(1, 3)),
    "NaN poses": lambda d: write_beat2(d / "n.npz", poses=np.full((T, 165), np.nan)),
    "NaN npy": lambda d: (np.save(d / "n.npy", np.full((T, 265), np.nan)), d / "n.npy")[1],
    "NaN show": lambda d: write_pickle(d / "n.pkl", show_clip(expression=np.full((T, 100), np.nan))),
    "text poses": lambda d: write_beat2(d / "s.npz", poses=np.full((T, 165), "x")),
    "text npy": lambda d: (np.save(d / "s.npy", np.full((T, 265), "abc")), d / "s.npy")[1],
    "pickle in npz": lambda d: write_beat2(d / "p.npz", poses=np.array([{"a": 1}] * T, dtype=object)),
    "pickle in npy": lambda d: (np.save(d / "p.npy", np.array([{"a": 1}], dtype=object)), d / "p.npy")[1],
    "unknown npz keys": lambda d: (np.savez(d / "u.npz", foo=rand(3), bar=rand(2)), d / "u.npz")[1],
    "shape-only amass": lambda d: (np.savez(d / "shape.npz", betas=rand(16), gender="male"), d / "shape.npz")[1],
    "bad rate": lambda d: write_beat2(d / "r.npz", mocap_frame_rate=np.int32(0)),
    "not a clip": lambda d: write_pickle(d / "c.pkl", [1, 2, 3]),
    "show missing root": lambda d: write_pickle(d / "c.pkl", {"body_pose_axis": rand(T, 63)}),
    "npz named pkl": lambda d: write_beat2(d / "z.npz").rename(d / "z.pkl") or d / "z.pkl",
    "npz named npy": lambda d: write_beat2(d / "z.npz").rename(d / "z.npy") or d / "z.npy",
    "single array npz": lambda d: (np.save(d / "a.npy", rand(3)), (d / "a.npy").rename(d / "a.npz"))[1],
    "garbage pkl": lambda d: (d / "g.pkl").write_bytes(b"\x80\x04not a pickle at all") and d / "g.pkl",
    "unknown extension": lambda d: (d / "take.bvh").write_text("HIERARCHY") and d / "take.bvh",
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_motion_format_error(tmp_path, case):
    path = BAD[case](tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImportNote)
        with pytest.raises(MotionFormatError) as err:
            load_motion(path)
    msg = str(err.value)
    assert isinstance(err.value, InputError)
    assert "\n" not in msg and path.name in msg, msg


# --- mirroring -------------------------------------------------------------------------------
def _world_rotation(pose: np.ndarray, joint: str) -> Rotation:
    rot = Rotation.identity()
    for j in (0, *L.chain_between("pelvis", joint)):
        rot = rot * Rotation.from_rotvec(pose[3 * j: 3 * j + 3])
    return rot


def _arm_direction(pose: np.ndarray, side: str) -> np.ndarray:
    elbow = L.joint_index(f"{side}_elbow")
    return _world_rotation(pose, f"{side}_shoulder").apply(np.array(L.CANONICAL_OFFSETS[elbow]))


def test_mirroring_twice_is_identity():
    poses = rand(2, T, 165)
    np.testing.assert_allclose(mirror_poses(mirror_poses(poses)), poses, atol=1e-15)
    trans = rand(T, 3)
    np.testing.assert_allclose(mirror_trans(mirror_trans(trans)), trans)


def test_mirrored_raised_left_arm_is_a_raised_right_arm():
    pose = np.zeros(165)
    pose[cols("left_shoulder")] = [0.0, 0.0, np.pi / 2]  # left arm from sideways (+x) to up (+y)
    assert _arm_direction(pose, "left") @ L.UP > 0.25
    mirrored = mirror_poses(pose)
    right = _arm_direction(mirrored, "right")
    np.testing.assert_allclose(right / np.linalg.norm(right), L.UP, atol=1e-12)
    assert not mirrored[cols("left_shoulder")].any()


def test_mirror_motion_flips_translation_sideways():
    m = DyadMotion.single(30, rand(T, 165), trans=np.tile([0.3, 1.0, 2.0], (T, 1)))
    np.testing.assert_allclose(mirror_motion(m).trans[0], np.tile([-0.3, 1.0, 2.0], (T, 1)))
