"""Figures without pyplot: the library's plots never switch matplotlib's global backend (a user's notebook or GUI
keeps its own), never open a window, and leave no figure registered with pyplot to close."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


def subplots(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] | None = None, **kwargs: Any
             ) -> tuple[Figure, Any]:
    """``pyplot.subplots`` for a standalone :class:`~matplotlib.figure.Figure` (``savefig`` renders with Agg)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)
