"""
The tools' figures: matplotlib's pyplot without a display, and a figure saved as a PNG.

``study``, ``study trip``, ``study latency`` and ``analyze`` draw with these, so every PNG
they write has the same back-end (``Agg``) and resolution (:data:`DPI`).
"""

from __future__ import annotations

DPI = 90  # dots per inch of the PNG files (small figures)


def pyplot():
    """Return ``matplotlib.pyplot`` on the ``Agg`` back-end (imported on first use)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save(fig, path, dpi: int = DPI) -> None:
    """Lay out ``fig``, write it to ``path`` as a PNG of ``dpi`` dots per inch, close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
