"""`dyadbot data`: turn public datasets into the training layout (docs/data.md).

    from dyadbot.data import ConvertSpec, convert_seamless, convert_beat2, convert_hoco
    summary, info = convert_seamless(ConvertSpec((Path("seamless"),), Path("clips"), jobs=2))

Each converter streams its sources, writes one folder per clip (motion.npz, audio.wav,
words.json, clip.json) atomically, skips what an earlier run finished, reports every skipped
item as one `SkippedItem` warning and returns a `Summary` of hours kept and dropped per reason.
"""

from dyadbot.data.beat2 import convert_beat2
from dyadbot.data.hoco import convert_hoco
from dyadbot.data.run import SkippedItem
from dyadbot.data.seamless import convert_seamless
from dyadbot.data.spec import ConvertSpec
from dyadbot.data.summary import Summary

__all__ = ["ConvertSpec", "SkippedItem", "Summary", "convert_beat2", "convert_hoco", "convert_seamless"]
