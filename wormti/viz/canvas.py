"""What every figure shares: matplotlib on the Agg backend, the error a figure raises, the instances it draws,
its title and legend, and its save (rendered here, written atomically by `io.files`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import analysis as an
from ..errors import FileError, InputError
from ..io.files import atomic_path
from ..io.results import Results

FIG_SUFFIXES = (".png", ".svg", ".pdf")
"""The figure formats a path may name (its suffix picks the format)."""
DPI = 120


class PlotError(InputError):
    """A figure that cannot be drawn from this file; the message says why and what to do."""


def pyplot():
    """matplotlib.pyplot on the Agg backend (headless), also for figures drawn on top of wormti.viz (the paper's):
    matplotlib stays in this layer."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def instances_of(res: Results, instances: Sequence[int] | None) -> list[int]:
    """The instance indices to draw (None: all); PlotError for an index the file does not hold or none at all."""
    if instances is None:
        return list(range(res.n_instances))
    out = [int(i) for i in instances]
    for i in out:
        if not 0 <= i < res.n_instances:
            raise PlotError(f"instance {i} does not exist (the file holds 0..{res.n_instances - 1})")
    if not out:
        raise PlotError("no instance to plot")
    return out


def set_title(ax_or_fig, what: str, attrs: Mapping[str, Any], title: str | None, fig: bool = False) -> None:
    """`title`, or "WHAT — source" (the file's case or study); on the figure (`fig`) or on the axes."""
    text = title or f"{what} — {an.source_title(attrs)}"
    if fig:
        ax_or_fig.suptitle(text, fontsize=10)
    else:
        ax_or_fig.set_title(text, fontsize=10)


def legend(ax, n: int) -> None:
    """A legend of n entries: inside the axes up to 16, beside them (in columns) beyond."""
    if n <= 16:
        ax.legend(fontsize=7 if n > 6 else 8, loc="best")
    else:
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5), ncol=max(1, n // 24))


def save_figure(fig, path: str | Path) -> Path:
    """Save `fig` at `path` (format from its suffix), whole or not at all (`io.files.atomic_path`); closes the
    figure. FileError with the fix when the path cannot be written."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            # the temporary name ends in .tmp: the format comes from the real suffix
            fig.savefig(tmp, dpi=DPI, format=path.suffix[1:].lower() or None)
    except OSError as exc:
        raise FileError(f"cannot write the figure {str(path)!r} ({exc.strerror or exc}); choose another path"
                        ) from None
    finally:
        close(fig)
    return path


def close(fig) -> None:
    """Release a figure not saved (e.g. when only its data is wanted)."""
    pyplot().close(fig)
