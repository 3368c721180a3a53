"""Errors of the generator runtime; each is an InputError, so the CLI prints one line, exit 2."""

from __future__ import annotations

from dyadbot.errors import InputError


class ModelDirError(InputError):
    """A model directory that is missing, incomplete or does not match its manifest."""


class ConversationError(InputError):
    """Conversation audio, a turns file or a transcript that cannot be used."""
