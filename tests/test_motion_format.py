"""DyadMotion: validation, read-only arrays, atomic save and load."""

import numpy as np
import pytest

from dyadbot.errors import MotionFormatError
from dyadbot.motion import DyadMotion


def make(P=2, T=20, E=10):
    rng = np.random.default_rng(0)
    return DyadMotion(30.0, rng.normal(0, 0.1, (P, T, 165)), rng.normal(size=(P, T, E)),
                      np.zeros((P, T, 3)), np.zeros((P, 10)), np.zeros((P, T), bool),
                      tuple(f"p{i}" for i in range(P)), "test")


def test_roundtrip_keeps_everything(tmp_path):
    m = make()
    m.save(tmp_path / "m.npz")
    back = DyadMotion.load(tmp_path / "m.npz")
    assert back.names == ("p0", "p1") and back.fps == 30.0 and back.n_frames == 20
    np.testing.assert_allclose(back.poses, m.poses, atol=1e-6)
    assert back.speaking.dtype == bool


def test_arrays_are_read_only():
    m = make()
    with pytest.raises(ValueError):
        m.poses[0, 0, 0] = 1.0


@pytest.mark.parametrize("change, message", [
    (dict(fps=0), "fps"),
    (dict(fps=float("nan")), "fps"),
    (dict(poses=np.zeros((2, 20, 160))), "poses"),
    (dict(poses=np.zeros((3, 20, 165))), "P = 1 or 2"),
    (dict(expressions=np.zeros((2, 20, 7))), "expressions"),
    (dict(trans=np.zeros((2, 19, 3))), "trans"),
    (dict(names=("a",)), "name"),
])
def test_invalid_motion_is_refused(change, message):
    m = make()
    fields = dict(fps=m.fps, poses=m.poses, expressions=m.expressions, trans=m.trans,
                  betas=m.betas, speaking=m.speaking, names=m.names, source="t")
    fields.update(change)
    with pytest.raises(MotionFormatError, match=message):
        DyadMotion(**fields)


def test_nan_is_refused_with_its_location():
    m = make()
    poses = m.poses.copy()
    poses[1, 5, 7] = np.nan
    with pytest.raises(MotionFormatError, match=r"NaN.*\(1, 5, 7\)"):
        DyadMotion(m.fps, poses, m.expressions, m.trans, m.betas, m.speaking, m.names)


def test_person_and_stack():
    m = make()
    a, b = m.person(0), m.person(1)
    assert a.n_people == 1 and a.names == ("p0",)
    both = DyadMotion.stack([a, b])
    np.testing.assert_array_equal(both.poses, m.poses)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", b"not a zip at all"])
def test_unreadable_files_raise_format_error(tmp_path, content):
    p = tmp_path / "bad.npz"
    p.write_bytes(content)
    with pytest.raises(MotionFormatError, match="bad.npz"):
        DyadMotion.load(p)


def test_pickled_object_in_npz_is_not_loaded(tmp_path):
    p = tmp_path / "evil.npz"
    np.savez(p, fps=30.0, poses=np.array([{"a": 1}], dtype=object))
    with pytest.raises(MotionFormatError, match="pickled"):
        DyadMotion.load(p)


def test_save_is_reproducible(tmp_path):
    make().save(tmp_path / "a.npz")
    make().save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    m = make()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", boom)
    with pytest.raises(RuntimeError):
        m.save(tmp_path / "out.npz")
    assert list(tmp_path.iterdir()) == []
