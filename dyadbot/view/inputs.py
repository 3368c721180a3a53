"""What `dyadbot view FILE…` shows: motion, a trajectory, a sound track, or a run's folder.

Each FILE is one of: a motion file any importer reads (BEAT2/AMASS/DyadMotion .npz, SHOW
.pkl, TalkSHOW .npy), a trajectory .npz, a sound file (.wav .flac .ogg .mp3), a video whose
sound track is the conversation (.mp4 .mkv .mov), or a folder holding such files (what
`dyadbot demo` and `dyadbot run` write: a motion, a trajectory, a video with sound). Motion
without a trajectory is retargeted here, with the project's retargeter, onto the robots
given (`--robots`); a trajectory without motion shows the robots alone.

Everything is read and checked before any server starts, so bad input is one line (an
`InputError` from the importers, or a `ViewError`) and nothing is served.
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from dyadbot.importers import MOTION_SUFFIXES
from dyadbot.motion import DyadMotion
from dyadbot.robot import RobotDescription
from dyadbot.trajectory import Trajectory
from dyadbot.view.audio import (
    AUDIO_SUFFIXES,
    VIDEO_SUFFIXES,
    SoundTrack,
    load_sound,
    sound_of_video,
)
from dyadbot.view.errors import ViewError

DEFAULT_RATE = 100.0  # Hz of a trajectory retargeted for the viewer (as `dyadbot retarget`)
DURATION_TOLERANCE = 0.1  # s: motion and trajectory lengths may differ this much unremarked


@dataclass(frozen=True, eq=False)
class ViewInput:
    """Everything the page shows: the robots' trajectory (and the robot of each track), the
    people's motion (None: robots only), the sound track (None: silent) and a title."""

    trajectory: Trajectory
    robots: tuple[RobotDescription, ...]
    motion: DyadMotion | None
    sound: SoundTrack | None
    title: str
    notes: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """Seconds on the timeline: the trajectory's length (as the video's)."""
        return self.trajectory.duration


@dataclass
class _Found:
    motion: list[Path]
    trajectory: list[Path]
    sound: list[Path]
    video: list[Path]


def gather(paths: Sequence[str | Path], robots: Sequence[RobotDescription] | None = None,
           mirror: bool = False, sound: str | Path | None = None, fps: float | None = None,
           rate: float = DEFAULT_RATE) -> ViewInput:
    """Read FILE… into a `ViewInput`.

    `robots`: the robots named on the command line (None: for a trajectory the installed
    robot of each track, for motion desk-dxl and desk-sts). `mirror`: a one-person motion
    drives both robots, the second mirrored. `sound` overrides any sound found. `fps`: frame
    rate of motion formats that store none. `rate`: control rate of an on-the-fly retarget.
    """
    if not paths:
        raise ViewError("nothing to show: give a motion file, a trajectory or a run folder")
    found = _Found([], [], [], [])
    for raw in paths:
        _classify(Path(raw), found)
    for what, items in (("motion file", found.motion), ("trajectory", found.trajectory)):
        if len(items) > 1:
            raise ViewError(f"{len(items)} {what}s given ({', '.join(str(p) for p in items)}); "
                            f"the viewer shows one — name the one you want")
    if not found.motion and not found.trajectory:
        raise ViewError(f"nothing to show in {', '.join(str(p) for p in paths)}: no motion file "
                        "or trajectory (.npz, .pkl, .npy) there")
    notes: list[str] = []
    motion = None
    if found.motion:
        from dyadbot.importers import load_motion

        motion = load_motion(found.motion[0], fps=fps)
    if found.trajectory:
        traj = Trajectory.load(found.trajectory[0])
        from dyadbot.robot_choice import robots_for

        chosen = robots_for(traj, list(robots) if robots else None)
        if mirror:
            notes.append("--mirror is for retargeting motion; the trajectory is shown as it is")
        if motion is not None and abs(motion.duration - traj.duration) > DURATION_TOLERANCE:
            notes.append(f"the motion lasts {motion.duration:.2f} s and the trajectory "
                         f"{traj.duration:.2f} s; the timeline follows the trajectory")
    else:
        motion, traj, chosen = _retargeted(motion, robots, mirror, rate, notes)
    track = _sound(sound, found, notes)
    if len(chosen) > 2:
        raise ViewError(f"the trajectory has {len(chosen)} robot tracks; the viewer seats at most 2")
    title = Path(paths[0]).name if len(paths) == 1 else " + ".join(Path(p).name for p in paths)
    return ViewInput(traj, tuple(chosen), motion, track, title, tuple(notes))


def _classify(p: Path, found: _Found) -> None:
    """Sort one FILE (or a folder's files) into motion, trajectory, sound or video."""
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and not f.name.startswith("."))
        for f in files:
            suffix = f.suffix.lower()
            if suffix in MOTION_SUFFIXES:
                _add_data(f, found)
            elif suffix in AUDIO_SUFFIXES:
                found.sound.append(f)
            elif suffix in VIDEO_SUFFIXES:
                found.video.append(f)
        return
    if not p.exists():
        raise ViewError(f"{p}: no such file or folder; check the path")
    suffix = p.suffix.lower()
    if suffix in MOTION_SUFFIXES:
        _add_data(p, found)
    elif suffix in AUDIO_SUFFIXES:
        found.sound.append(p)
    elif suffix in VIDEO_SUFFIXES:
        found.video.append(p)
    else:
        raise ViewError(f"{p}: the viewer shows motion ({', '.join(MOTION_SUFFIXES)}), "
                        f"trajectories (.npz), sound ({', '.join(AUDIO_SUFFIXES)}, or a video's "
                        f"sound track) and run folders; not {suffix or 'a file without extension'}")


def _add_data(p: Path, found: _Found) -> None:
    (found.trajectory if _is_trajectory(p) else found.motion).append(p)


def _is_trajectory(p: Path) -> bool:
    """An .npz holding a trajectory's 'fps' and 'robots'; anything else is read as motion
    (and an unreadable file gets the importers' one-line error)."""
    if p.suffix.lower() != ".npz":
        return False
    try:
        with zipfile.ZipFile(p) as z:
            names = {n[:-4] if n.endswith(".npy") else n for n in z.namelist()}
    except (OSError, zipfile.BadZipFile, ValueError):
        return False
    return {"fps", "robots"} <= names


def _retargeted(motion: DyadMotion, robots: Sequence[RobotDescription] | None, mirror: bool,
                rate: float, notes: list[str]):
    """Motion without a trajectory: retarget it onto `robots` as `dyadbot replay` does.
    Returns the motion the robots perform (with its mirror image under --mirror), the
    trajectory and the robots."""
    from dyadbot.robot import load_robot
    from retarget import retarget_motion

    chosen = list(robots) if robots else [load_robot("desk-dxl"), load_robot("desk-sts")]
    if motion.n_people == 1 and not mirror and len(chosen) == 2:
        chosen = chosen[:1]
        notes.append(f"one person; driving {chosen[0].name} only (use --mirror to drive both)")
    traj, _ = retarget_motion(motion, chosen, rate=rate, mirror=mirror)
    if mirror:
        from dyadbot.mirror import mirror_motion

        motion = DyadMotion.stack([motion, mirror_motion(motion)], source=motion.source)
    return motion, traj, chosen


def _sound(explicit: str | Path | None, found: _Found, notes: list[str]) -> SoundTrack | None:
    """The sound track: `--sound`, else a sound file found, else a video's sound track."""
    if explicit is not None:
        return load_sound(Path(explicit))
    if len(found.sound) > 1:
        notes.append(f"{len(found.sound)} sound files found; playing {found.sound[0].name} "
                     "(choose another with --sound)")
    if found.sound:
        return load_sound(found.sound[0])
    for video in found.video:
        track = sound_of_video(video)
        if track is not None:
            return track
    return None
