"""The thesis's figures (chapters 2, 4, 5): :data:`SPECS` (names, inputs, captions) and :func:`draw`.

``granpost.figures.specs`` imports no plotting library; :func:`draw` loads
:mod:`granpost.figures.draw` (matplotlib) when first called.
"""

from __future__ import annotations

from .specs import SPECS, caption_text, write_captions

__all__ = ["SPECS", "caption_text", "draw", "write_captions"]


def draw(name, inputs, png, **overrides):
    """Draw figure ``name`` (see :func:`granpost.figures.draw.draw`)."""
    from .draw import draw as _draw

    return _draw(name, inputs, png, **overrides)
