"""Procedural SMPL-X motion of one person from rule events and their own audio's energy.

Rotations are composed with scipy's Rotation: each rule gives per-frame axis-angle deltas of
a joint, expressed in the joint's parent frame, that pre-multiply the rest rotation. Axes
follow SMPL-X (x left, y up, z forward): +x on the neck or head tilts the face down (a nod),
-x on a shoulder raises that arm forward, +z on the left shoulder (-z on the right) opens the
arm sideways, -y on the left elbow (+y on the right) bends it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d, uniform_filter1d
from scipy.spatial.transform import Rotation

from dyadbot import smplx_layout as L
from dyadbot.corpus.calibration import BEAT2, SMILE_SPAN, global_rotations
from dyadbot.corpus.identity import EMOTIONS, Identity
from dyadbot.demo_motion import rest_pose

EXPRESSION_DIM = 100  # FLAME's 100 coefficients, as BEAT2 stores them


@dataclass(frozen=True)
class MotionParams:
    """Sizes and timings of the motion rules (radians, seconds)."""

    # shoulder swing of a loud stroke: 1.8 x BEAT2's p95 shoulder deviation, so that the
    # corpus's speaking-frame p95 comes out near BEAT2's (strokes are brief excursions)
    stroke_size: float = round(1.8 * BEAT2.shoulder_dev_p95, 3)
    elbow_ratio: float = round(BEAT2.elbow_dev_p95 / BEAT2.shoulder_dev_p95, 3)  # elbow / shoulder (BEAT2 p95s)
    wrist_ratio: float = round(0.5 * BEAT2.wrist_dev_p95 / BEAT2.shoulder_dev_p95, 3)  # wrist flick
    prep: float = 0.6  # preparation starts this long before the stroke
    stroke_half: float = 0.08  # the stroke's fast phase lasts ±this around the stroke time
    stroke_hold: float = 0.3  # fraction of the excursion kept after the stroke ...
    retract: float = 0.5  # ... and let go over this long
    nod_width: float = 0.5  # a nod's down-and-up lasts this long, lowest at the event time
    speaker_nod_scale: float = 0.6  # a speaker's accent nod is this much of their listener nod
    neck_share: float = 0.35  # share of a nod (and of gaze noise) taken by the neck
    jaw_max: float = BEAT2.jaw_open_p95  # jaw opening at loud speech (BEAT2 p95)
    mouth_open: float = 0.5  # FLAME "mouth_open" cue per unit loudness
    smile_size: float = round(SMILE_SPAN, 3)  # a full smile (BEAT2's 5-95 % span of the cue)
    smile_rise: float = 0.4
    smile_decay: float = 0.6
    happy_smile: float = 0.3  # a happy speaker's baseline smile, in smile_size units
    head_noise: tuple[float, float, float] = (0.035, 0.08, 0.08)  # slow head wander std: pitch, yaw, roll
    spine_noise: float = 0.012
    arm_noise: float = 0.03
    noise_sigma: float = 0.6  # seconds: smoothing of the wander
    breath_size: float = 0.012
    emotion_ramp: float = 0.8  # emotion posture fades in and out over this long
    lean_ramp: float = 1.5
    listener_mirror: float = 0.3  # share of the speaker's emotion a listener takes on

    def to_dict(self) -> dict:
        return asdict(self)


# Posture deltas per emotion while speaking (happy: up and open; sad: slumped and closed).
POSTURE = {
    "neutral": {},
    "happy": {"spine3": (-0.05, 0.0, 0.0), "neck": (-0.06, 0.0, 0.0),
              "left_shoulder": (0.0, 0.0, 0.10), "right_shoulder": (0.0, 0.0, -0.10)},
    "sad": {"spine2": (0.08, 0.0, 0.0), "neck": (0.10, 0.0, 0.0),
            "left_shoulder": (0.0, 0.0, -0.06), "right_shoulder": (0.0, 0.0, 0.06)},
}
# Beat-gesture direction per emotion, for the left arm (the right arm mirrors: y, z negated):
# shoulder axis-angle per unit stroke, elbow bend per unit, size gain, hand opening.
GESTURE = {
    "neutral": ((-0.8, 0.0, 0.35), 1.0, 1.0, 0.3),
    "happy": ((-0.9, 0.0, 0.75), 0.8, 1.2, 0.6),  # up and open, palm opens
    "sad": ((-0.5, 0.0, -0.15), 1.2, 0.6, -0.2),  # low and closed, hand curls
}
_FINGERS = ("index", "middle", "pinky", "ring")


@dataclass(frozen=True)
class Stroke:
    time: float
    size: float  # radians of shoulder swing
    hand: str  # "left", "right" or "both"
    emotion: str


@dataclass(frozen=True)
class Nod:
    time: float  # lowest point of the head
    size: float  # radians


@dataclass(frozen=True)
class Smile:
    time: float  # the smile starts to rise
    size: float  # expression units
    hold: float  # seconds at full size


@dataclass
class PersonInput:
    """Everything the motion of one person depends on (T frames at fps)."""

    identity: Identity
    fps: float
    loudness: np.ndarray  # (T,) 0..1.2 of their own channel
    speaking: np.ndarray  # (T,) bool, own turns
    listening: np.ndarray  # (T,) bool, the partner's turns while not speaking
    emotion: np.ndarray  # (T, 3) weights of EMOTIONS
    strokes: list[Stroke] = field(default_factory=list)
    nods: list[Nod] = field(default_factory=list)
    smiles: list[Smile] = field(default_factory=list)


def gaze_rest_pose() -> np.ndarray:
    """BEAT2's rest posture with fingers relaxed and the head turned to look straight ahead.

    Seated face to face, the partner is straight ahead: the neck gets the correction that
    makes the head's forward axis the body's +z (yaw 0, pitch 0), keeping BEAT2's head roll.
    """
    pose = rest_pose()
    for side, sign in (("left", -1.0), ("right", 1.0)):
        for finger in _FINGERS:
            for level, curl in enumerate(BEAT2.finger_curl):
                pose[L.pose_columns([L.joint_index(f"{side}_{finger}{level + 1}")])] = (0.0, 0.0, sign * curl)
    head, neck = L.joint_index("head"), L.joint_index("neck")
    rot = global_rotations(pose[None], head + 1)[0]
    fwd = rot[head][:, 2]
    align, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [fwd])
    parent = Rotation.from_matrix(rot[L.PARENTS[neck]])
    local = parent.inv() * align * parent  # the global correction, in the neck's parent frame
    cols = L.pose_columns([neck])
    pose[cols] = (local * Rotation.from_rotvec(pose[cols])).as_rotvec()
    return pose


def gesture_profile(tau: np.ndarray, p: MotionParams) -> np.ndarray:
    """Excursion (0..1) of a beat gesture at time `tau` from its stroke; fastest at tau = 0."""
    out = np.zeros_like(tau)
    h, r = p.stroke_half, p.stroke_hold
    a = (tau >= -p.prep) & (tau < -h)
    out[a] = 0.5 * (1 - np.cos(np.pi * (tau[a] + p.prep) / (p.prep - h)))
    b = (tau >= -h) & (tau < h)
    out[b] = 1 - (1 - r) * 0.5 * (1 - np.cos(np.pi * (tau[b] + h) / (2 * h)))
    c = (tau >= h) & (tau < h + p.retract)
    out[c] = r * 0.5 * (1 + np.cos(np.pi * (tau[c] - h) / p.retract))
    return out


def bump(tau: np.ndarray, width: float) -> np.ndarray:
    """Raised cosine: 1 at tau = 0, 0 beyond ±width/2."""
    x = np.clip(tau / (width / 2), -1.0, 1.0)
    return 0.5 * (1 + np.cos(np.pi * x))


def smile_profile(tau: np.ndarray, hold: float, p: MotionParams) -> np.ndarray:
    """0 → 1 over smile_rise from tau = 0, held, then back to 0 over smile_decay."""
    out = np.zeros_like(tau)
    a = (tau >= 0) & (tau < p.smile_rise)
    out[a] = 0.5 * (1 - np.cos(np.pi * tau[a] / p.smile_rise))
    out[(tau >= p.smile_rise) & (tau < p.smile_rise + hold)] = 1.0
    c = (tau >= p.smile_rise + hold) & (tau < p.smile_rise + hold + p.smile_decay)
    out[c] = 0.5 * (1 + np.cos(np.pi * (tau[c] - p.smile_rise - hold) / p.smile_decay))
    return out


def _mirror(v: tuple[float, float, float], side: str) -> np.ndarray:
    x, y, z = v
    return np.array([x, y, z]) if side == "left" else np.array([x, -y, -z])


class _Deltas:
    """Per-joint lists of (T, 3) axis-angle deltas, composed in order onto the rest pose."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.by_joint: dict[str, list[np.ndarray]] = {}

    def add(self, joint: str, rotvec_t: np.ndarray) -> None:
        self.by_joint.setdefault(joint, []).append(np.asarray(rotvec_t, dtype=np.float64))

    def apply(self, rest: np.ndarray) -> np.ndarray:
        poses = np.tile(rest, (self.n, 1))
        for joint, deltas in self.by_joint.items():
            cols = L.pose_columns([L.joint_index(joint)])
            r = Rotation.from_rotvec(poses[:, cols])
            for d in deltas:
                r = Rotation.from_rotvec(d) * r
            poses[:, cols] = r.as_rotvec()
        return poses


def person_motion(inp: PersonInput, p: MotionParams, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(poses (T, 165), expressions (T, 100)) of one person."""
    T, fps = inp.loudness.size, inp.fps
    t = np.arange(T) / fps
    who = inp.identity
    d = _Deltas(T)
    expr = np.zeros((T, EXPRESSION_DIM))

    # emotion posture while speaking: it settles in the `emotion_ramp` before a turn starts
    # and leaves in the one after it ends, so it never shifts a nod or stroke inside the turn
    ramp = max(1, int(round(p.emotion_ramp * fps)))
    emo = uniform_filter1d(inp.emotion, ramp, axis=0, mode="nearest")

    def settled(mask: np.ndarray) -> np.ndarray:
        grown = maximum_filter1d(mask.astype(float), 2 * (ramp // 2) + 1, mode="nearest")
        return uniform_filter1d(grown, ramp, mode="nearest")

    for k, name in enumerate(EMOTIONS):
        w = settled(inp.speaking & (inp.emotion[:, k] > 0.5))
        for joint, rv in POSTURE[name].items():
            d.add(joint, w[:, None] * np.asarray(rv)[None, :])

    # beat gestures: shoulder swing and elbow bend follow the gesture profile
    arm = {s: {"shoulder": np.zeros((T, 3)), "elbow": np.zeros((T, 3)), "wrist": np.zeros((T, 3)),
               "open": np.zeros(T)}
           for s in ("left", "right")}
    for s in inp.strokes:
        direction, elbow, _, opening = GESTURE[s.emotion]
        lo, hi = np.searchsorted(t, [s.time - p.prep, s.time + p.stroke_half + p.retract])
        g = s.size * gesture_profile(t[lo:hi] - s.time, p)
        for side in (("left", "right") if s.hand == "both" else (s.hand,)):
            arm[side]["shoulder"][lo:hi] += g[:, None] * _mirror(direction, side)[None, :]
            bend = _mirror((0.0, -p.elbow_ratio * elbow, 0.0), side)
            arm[side]["elbow"][lo:hi] += g[:, None] * bend[None, :]
            flick = _mirror((0.0, 0.0, -p.wrist_ratio), side)  # the hand tips down with the beat
            arm[side]["wrist"][lo:hi] += g[:, None] * flick[None, :]
            arm[side]["open"][lo:hi] += opening * g / max(p.stroke_size, 1e-6)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        d.add(f"{side}_shoulder", arm[side]["shoulder"])
        d.add(f"{side}_elbow", arm[side]["elbow"])
        d.add(f"{side}_wrist", arm[side]["wrist"])
        for finger in _FINGERS:
            for level, curl in enumerate(BEAT2.finger_curl):
                z = np.zeros((T, 3))
                z[:, 2] = -sign * curl * np.clip(arm[side]["open"], -0.5, 1.0)  # open = less curl
                d.add(f"{side}_{finger}{level + 1}", z)

    # nods: head (and a share on the neck) pitches down and back up
    nod = np.zeros(T)
    for n in inp.nods:
        lo, hi = np.searchsorted(t, [n.time - p.nod_width / 2, n.time + p.nod_width / 2])
        nod[lo:hi] += n.size * bump(t[lo:hi] - n.time, p.nod_width)
    d.add("head", np.stack([(1 - p.neck_share) * nod, np.zeros(T), np.zeros(T)], axis=1))
    d.add("neck", np.stack([p.neck_share * nod, np.zeros(T), np.zeros(T)], axis=1))

    # listener lean forward and breathing
    lean = uniform_filter1d(inp.listening.astype(float), max(1, int(round(p.lean_ramp * fps))), mode="nearest")
    d.add("spine1", np.stack([who.lean * lean, np.zeros(T), np.zeros(T)], axis=1))
    phase = rng.uniform(0, 2 * np.pi)
    breath = np.sin(2 * np.pi * t / who.breath_period + phase)
    d.add("spine3", np.stack([-p.breath_size * breath, np.zeros(T), np.zeros(T)], axis=1))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        z = np.zeros((T, 3))
        z[:, 2] = sign * p.breath_size * breath
        d.add(f"{side}_collar", z)

    # slow wander (smoothed noise) on the head, spine and arms; gaze stays on the partner
    def wander(size) -> np.ndarray:
        x = gaussian_filter1d(rng.standard_normal((T, 3)), p.noise_sigma * fps, axis=0, mode="reflect")
        return np.asarray(size) * x / np.maximum(x.std(axis=0), 1e-9)

    head = wander(p.head_noise)
    d.add("head", (1 - p.neck_share) * head)
    d.add("neck", p.neck_share * head)
    for joint in ("spine1", "spine2"):
        d.add(joint, wander(p.spine_noise))
    for joint in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow"):
        d.add(joint, wander(p.arm_noise))

    # jaw and mouth from the energy envelope of their own channel
    env = np.clip(inp.loudness, 0.0, 1.0)
    d.add("jaw", np.stack([p.jaw_max * env, np.zeros(T), np.zeros(T)], axis=1))
    for k, w in L.EXPRESSION_CUES["mouth_open"].items():
        expr[:, k] += p.mouth_open * w * env

    # smiles: the listener's reactions plus a baseline with a happy speaker (a listener takes
    # on `listener_mirror` of the speaker's happiness)
    smile = p.happy_smile * p.smile_size * emo[:, EMOTIONS.index("happy")]
    for s in inp.smiles:
        lo = np.searchsorted(t, s.time)
        hi = np.searchsorted(t, s.time + p.smile_rise + s.hold + p.smile_decay)
        smile[lo:hi] += s.size * smile_profile(t[lo:hi] - s.time, s.hold, p)
    for k, w in L.EXPRESSION_CUES["smile"].items():
        expr[:, k] += w * smile

    return d.apply(gaze_rest_pose()), expr
