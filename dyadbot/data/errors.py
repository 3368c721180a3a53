"""Why one dataset item (a file, a tar member, a participant, a clip folder) was skipped.

Every reason is an `InputError` subclass whose class attribute `reason` is the short heading
the summary counts it under; the message is the one line printed for that item. A converter
catches these per item, reports them and goes on: one bad item never stops a run.
"""

from __future__ import annotations

from dyadbot.errors import InputError


class SkipItem(InputError):
    """One item cannot be converted; the run goes on without it."""

    reason = "unusable"


class CorruptInput(SkipItem):
    """A file or tar member cannot be decoded (truncated, damaged, wrong shapes, NaN)."""

    reason = "corrupt or unreadable"


class ForeignInput(SkipItem):
    """A file that belongs to another dataset (or to none) was found among the sources."""

    reason = "not a file of this dataset"


class IncompleteInput(SkipItem):
    """A part the item needs is missing (a participant's .wav, a BEAT2 TextGrid, ...)."""

    reason = "incomplete (a part is missing)"


class MismatchedInput(SkipItem):
    """The parts of an item disagree (motion and audio lengths, frame rates)."""

    reason = "parts do not match"


class TruncatedShard(SkipItem):
    """A tar shard ends in the middle of a member; the rest of that shard is lost."""

    reason = "truncated tar shard"
