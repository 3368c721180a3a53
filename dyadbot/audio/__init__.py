"""Audio and text features at the motion frame rate (30 fps); numpy + librosa, no torch.

    samples, sr = load_audio("talk.wav")                 # float32 mono at 16 kHz
    feats = extract_features(samples, sr, read_words("talk.TextGrid"))
    x = feats.stack()                                    # (T, D), T = round(duration * 30)
    stats = FeatureStats.fit([feats]); x = stats.apply(feats)

See docs/features.md for every feature's definition.
"""

from dyadbot.audio.errors import AudioError, TranscriptError
from dyadbot.audio.features import (
    FEATURE_NAMES,
    AudioFeatures,
    FeatureConfig,
    extract_features,
    features_from_file,
)
from dyadbot.audio.framing import frame_count, frame_times
from dyadbot.audio.io import load_audio, resample
from dyadbot.audio.stats import FeatureStats
from dyadbot.audio.text import TextFrames, WordEmbedder, text_frames
from dyadbot.audio.transcript import Word, read_words

__all__ = [
    "FEATURE_NAMES", "AudioError", "AudioFeatures", "FeatureConfig", "FeatureStats",
    "TextFrames", "TranscriptError", "Word", "WordEmbedder", "extract_features",
    "features_from_file", "frame_count", "frame_times", "load_audio", "read_words",
    "resample", "text_frames",
]
