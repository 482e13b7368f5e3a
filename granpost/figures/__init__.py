"""The thesis's figures (chapters 2, 4, 5): :data:`SPECS` (names, inputs, captions) and :func:`draw`.

``granpost.figures.specs`` imports no plotting library; :func:`draw` loads
:mod:`granpost.figures.draw` (matplotlib) when first called.
"""

from __future__ import annotations

from .specs import SPECS, caption_text, write_captions

__all__ = ["SPECS", "caption_text", "draw", "write_captions"]


def draw(name, inputs, png, **overrides):
    """Draw figure ``name`` from ``inputs`` into ``png`` (see :func:`granpost.figures.draw.draw`).

    Parameters
    ----------
    name : str
        A key of :data:`SPECS`, e.g. ``"fig_4_27"``.
    inputs : dict
        The spec's input keys -> coarse-grained files (or lists of files).
    png : str or pathlib.Path
        The PNG to write; the data behind it goes beside it as ``.nc``.
    **overrides
        Spec entries to replace.

    Returns
    -------
    pathlib.Path
    """
    from .draw import draw as _draw

    return _draw(name, inputs, png, **overrides)
