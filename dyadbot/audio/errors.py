"""Errors a user can cause with audio or transcript files (both are `InputError`s)."""

from dyadbot.errors import InputError


class AudioError(InputError):
    """An audio file is missing, empty, undecodable or has no samples, or an argument is bad."""


class TranscriptError(InputError):
    """A word-timing file (TextGrid, JSON, TSV) is missing or malformed."""


class AudioNote(UserWarning):
    """Something about an audio file the user should know; it is still used (e.g. cut short)."""
