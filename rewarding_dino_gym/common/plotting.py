"""Figures without pyplot: the library's plots never switch matplotlib's global backend (a user's notebook or GUI
keeps its own), never open a window, and leave no figure registered with pyplot to close."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


def subplots(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] | None = None, **kwargs: Any
             ) -> tuple[Figure, Any]:
    """``pyplot.subplots`` for a standalone :class:`~matplotlib.figure.Figure` (``savefig`` renders with Agg).

    Args:
        nrows: rows of axes.
        ncols: columns of axes.
        figsize: the figure's size in inches; None: matplotlib's default.
        **kwargs: passed to ``Figure.subplots`` (``sharex``, ``squeeze``, ...).

    Returns:
        ``(figure, axes)``, as ``pyplot.subplots`` returns them.

    Example:
        >>> fig, ax = subplots(figsize=(3, 2))
        >>> fig.get_size_inches().tolist()
        [3.0, 2.0]
    """
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)
