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
from dyadbot.smplx_layout import rest_pose

EXPRESSION_DIM = 100  # FLAME's 100 coefficients, as BEAT2 stores them


@dataclass(frozen=True)
class MotionParams:
    """Sizes and timings of the motion rules (radians, seconds)."""

    # shoulder swing of a loud stroke: 1.2 x BEAT2's p95 shoulder deviation (strokes ride on
    # the gesture-unit hold below, which carries the rest of the arm's excursion)
    stroke_size: float = round(1.2 * BEAT2.shoulder_dev_p95, 3)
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
    # gesture units (McNeill): strokes of one arm less than `unit_gap` apart share one hold in
    # gesture space (hands up in front of the chest), reached over `unit_rise` before the
    # first preparation and let go over `unit_release` after the last retraction. Each unit
    # draws its own posture (shoulder forward / open, elbow bend, wrist) and hand shape.
    unit_gap: float = 1.6
    unit_rise: float = 0.45
    unit_release: float = 0.7
    unit_forward: tuple[float, float] = (0.1, 0.32)  # shoulder raise forward (rad)
    unit_open: tuple[float, float] = (-0.1, 0.25)  # shoulder opening (rad)
    unit_elbow: tuple[float, float] = (0.45, 1.05)  # extra elbow bend (rad)
    unit_swing: float = 0.15  # shoulder swing about the vertical, uniform ± this (rad)
    # the forearm turns (pronation/supination) per unit, uniform ± this (rad), shared by the
    # elbow's and the wrist's x axes: on BEAT2 2_scott_0_1_1 the wrist's x rotation is
    # 1.03-1.13 × the elbow's (correlation 0.85; shoulders, elbows and collars predict it
    # with R² 0.95-0.98), where drawing the wrist on its own gave R² 0.05-0.1 and a wrist
    # the body tokenizer could not keep (0.27 of its range)
    unit_twist: float = 0.6
    forearm_wrist: float = 1.1  # wrist x turn per radian of elbow x turn
    unit_wrist: tuple[float, float] = (0.15, 0.15)  # wrist side bend, deviation: uniform ± (rad)
    wrist_drift: tuple[float, float, float] = (1.0, 1.0, 1.0)  # wrist's own drift, × unit_drift
    unit_drift: float = 0.07  # arm drift while holding (std, rad), smoothed by drift_sigma
    drift_sigma: float = 0.1
    hand_drift: float = 0.15  # finger curl drift while holding (std, rad) ...
    hand_sigma: float = 0.07  # ... smoothed by this (fingers move quicker than arms)
    collar_share: float = 0.2  # the collar (shoulder blade) follows this share of the shoulder
    collar_drift: float = 0.05  # and moves on its own while gesturing (std, rad)
    hand_shape: float = 0.33  # finger curl change per unit and per stroke (std, rad)
    # fingers curl together (synergy): curls of fingers k apart correlate finger_coupling**k
    # (BEAT2 2_scott_0_1_1, first knuckles: neighbours 0.65-0.88, index-pinky 0.2-0.26)
    finger_coupling: float = 0.75
    thumb_shape: float = 0.2
    # speech-driven head motion: band-limited noise (smoothed by speech_head_sigma) during
    # the person's own turns, scaled by 0.4 + loudness (real speakers' heads move with their
    # speech at about 1 Hz; BEAT2's head speed/std is 5.5 s^-1)
    speech_head: tuple[float, float, float] = (0.035, 0.045, 0.03)  # std: pitch, yaw, roll
    speech_head_sigma: float = 0.13
    speech_spine: float = 0.025  # torso sway with speech (std, rad, spine1 and spine2)
    listener_head: tuple[float, float, float] = (0.018, 0.025, 0.018)  # small quick head motion
    listener_head_sigma: float = 0.15
    jaw_sigma: float = 2.0  # frames of smoothing of the loudness before it opens the jaw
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
_FINGER_PLACE = {"index": 0, "middle": 1, "ring": 2, "pinky": 3}  # across the hand


def finger_mix(coupling: float) -> np.ndarray:
    """(4, 4) M with M·M^T the curls' correlation (coupling ** fingers apart), in
    `_FINGERS` order: M @ independent normals gives fingers that curl together."""
    k = np.array([_FINGER_PLACE[f] for f in _FINGERS])
    return np.linalg.cholesky(float(coupling) ** np.abs(k[:, None] - k[None, :]))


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


def gesture_units(strokes: list[Stroke], p: MotionParams
                  ) -> list[tuple[str, float, float, str, list[Stroke]]]:
    """(side, hold start, hold end, emotion, strokes) of each gesture unit: the strokes of one
    arm less than `unit_gap` apart, held in gesture space from the first preparation to the
    last retraction."""
    units = []
    for side in ("left", "right"):
        mine = sorted((s for s in strokes if s.hand in (side, "both")), key=lambda s: s.time)
        group: list[Stroke] = []
        for s in [*mine, None]:
            if group and (s is None or s.time - group[-1].time > p.unit_gap):
                units.append((side, group[0].time - p.prep, group[-1].time + p.stroke_half + p.retract,
                              group[0].emotion, group))
                group = []
            if s is not None:
                group.append(s)
    return units


def hold_envelope(t: np.ndarray, a: float, b: float, p: MotionParams) -> np.ndarray:
    """0 → 1 over `unit_rise` before `a`, 1 until `b`, → 0 over `unit_release`."""
    out = np.zeros_like(t)
    up = (t >= a - p.unit_rise) & (t < a)
    out[up] = 0.5 * (1 - np.cos(np.pi * (t[up] - a + p.unit_rise) / p.unit_rise))
    out[(t >= a) & (t <= b)] = 1.0
    down = (t > b) & (t < b + p.unit_release)
    out[down] = 0.5 * (1 + np.cos(np.pi * (t[down] - b) / p.unit_release))
    return out


def _add_unit(arm: dict[str, np.ndarray], t: np.ndarray, a: float, b: float, emotion: str,
              members: list[Stroke], p: MotionParams, rng: np.random.Generator, side: str) -> None:
    """One gesture unit's hold posture, drift and hand shapes onto one arm's deltas."""
    gain = GESTURE[emotion][2]
    fwd = rng.uniform(*p.unit_forward) * gain
    opening = rng.uniform(*p.unit_open) + (0.15 if emotion == "happy" else 0.0)
    bend = rng.uniform(*p.unit_elbow)
    swing = rng.uniform(-p.unit_swing, p.unit_swing)
    u = rng.uniform(-1.0, 1.0, 3)  # forearm twist, wrist side bend, wrist deviation
    twist = u[0] * p.unit_twist
    wrist = np.array([p.forearm_wrist * twist, *(u[1:] * np.asarray(p.unit_wrist))])
    mix = finger_mix(p.finger_coupling)
    shape = mix @ rng.normal(0.0, p.hand_shape, len(_FINGERS))
    thumb = rng.normal(0.0, p.thumb_shape, 3)
    lo, hi = np.searchsorted(t, [a - p.unit_rise, b + p.unit_release])
    if hi <= lo:
        return
    tt = t[lo:hi]
    h = hold_envelope(tt, a, b, p)[:, None]
    fps = 1.0 / (t[1] - t[0]) if t.size > 1 else 30.0
    def noise(n: int, sigma: float, size: float) -> np.ndarray:
        x = gaussian_filter1d(rng.standard_normal((tt.size, n)), sigma * fps, axis=0, mode="nearest")
        return size * x / np.maximum(x.std(axis=0), 1e-9)

    drift = noise(9, p.drift_sigma, p.unit_drift)
    drift[:, 3:6] *= 1.8  # the forearm moves more than the upper arm
    drift[:, 6:9] *= np.asarray(p.wrist_drift)[None, :]
    drift[:, 6] += p.forearm_wrist * drift[:, 3]  # the wrist turns with the forearm
    collar = noise(3, p.drift_sigma, p.collar_drift)
    fingers = noise(len(_FINGERS), p.hand_sigma, p.hand_drift) @ mix.T
    arm["shoulder"][lo:hi] += h * (_mirror((-fwd, swing, opening), side)[None, :] + drift[:, 0:3])
    arm["collar"][lo:hi] += h * collar
    arm["elbow"][lo:hi] += h * (_mirror((twist, -bend, 0.0), side)[None, :] + drift[:, 3:6])
    arm["wrist"][lo:hi] += h * (_mirror(tuple(wrist), side)[None, :] + drift[:, 6:9])
    arm["curl"][lo:hi] += h * (shape[None, :] + fingers)
    arm["thumb"][lo:hi] += h * thumb[None, :]
    for s in members:  # each stroke reshapes the hand on its way
        g = gesture_profile(tt - s.time, p)[:, None]
        arm["curl"][lo:hi] += g * (mix @ rng.normal(0.0, p.hand_shape, len(_FINGERS)))[None, :]
        arm["thumb"][lo:hi] += g * rng.normal(0.0, p.thumb_shape, 3)[None, :]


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
               "open": np.zeros(T), "curl": np.zeros((T, len(_FINGERS))), "thumb": np.zeros((T, 3)),
               "collar": np.zeros((T, 3))}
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
    units = gesture_units(inp.strokes, p)
    for side, a, b, emotion, members in units:
        _add_unit(arm[side], t, a, b, emotion, members, p, rng, side)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        d.add(f"{side}_shoulder", arm[side]["shoulder"])
        d.add(f"{side}_collar", p.collar_share * arm[side]["shoulder"] + arm[side]["collar"])
        d.add(f"{side}_elbow", arm[side]["elbow"])
        d.add(f"{side}_wrist", arm[side]["wrist"])
        for finger in _FINGERS:
            for level, curl in enumerate(BEAT2.finger_curl):
                z = np.zeros((T, 3))
                z[:, 2] = -sign * curl * np.clip(arm[side]["open"], -0.5, 1.0)  # open = less curl
                z[:, 2] += sign * arm[side]["curl"][:, _FINGERS.index(finger)] * (1.0 - 0.3 * level)
                d.add(f"{side}_{finger}{level + 1}", z)
        for level in range(3):
            d.add(f"{side}_thumb{level + 1}", arm[side]["thumb"] * (1.0 - 0.3 * level) * _mirror((1, 1, 1), side))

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
    for joint in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"):
        d.add(joint, wander(p.arm_noise))

    # speech-driven head motion while holding the floor, quicker small motion while listening
    def quick(size, sigma) -> np.ndarray:
        x = gaussian_filter1d(rng.standard_normal((T, 3)), sigma * fps, axis=0, mode="reflect")
        return np.asarray(size) * x / np.maximum(x.std(axis=0), 1e-9)

    talking = settled(inp.speaking)
    loud = gaussian_filter1d(np.clip(inp.loudness, 0.0, 1.0), 0.2 * fps)
    head = quick(p.speech_head, p.speech_head_sigma) * (talking * (0.4 + loud))[:, None]
    head += quick(p.listener_head, p.listener_head_sigma) * settled(inp.listening)[:, None]
    for joint in ("spine1", "spine2"):
        d.add(joint, quick(p.speech_spine, 2 * p.speech_head_sigma) * (talking * (0.4 + loud))[:, None])
    d.add("head", (1 - p.neck_share) * head)
    d.add("neck", p.neck_share * head)

    # jaw and mouth from the energy envelope of their own channel
    env = np.clip(gaussian_filter1d(inp.loudness, p.jaw_sigma), 0.0, 1.0)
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
