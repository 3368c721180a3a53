"""The optional `view` extra: import viser, or say in one line how to install it."""

from __future__ import annotations

from types import ModuleType

from dyadbot.view.errors import ViewerExtraMissing

VISER_PACKAGES = ("viser", "msgspec", "trimesh", "websockets", "zstandard", "rich")


def require_viser() -> ModuleType:
    """The `viser` module; `ViewerExtraMissing` when it (or a package it needs) is missing."""
    try:
        import viser
    except ModuleNotFoundError as e:
        top = (e.name or "viser").split(".")[0]
        if top in VISER_PACKAGES:
            raise ViewerExtraMissing(top) from None
        raise
    return viser
