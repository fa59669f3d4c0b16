"""How figures are saved: the file formats and the resolution, the one place that renders a figure to bytes.

Every command and study that draws hands its figures, by file stem, to
:func:`figure_files`, which renders each in every format of a
:class:`FigureOutput` (default 300-dpi PNG plus PDF) and returns ``{file name: bytes}``
for :func:`hipslip_casadi.io.write_files` to write atomically with the rest of the
result set. No other module names a figure format.

The vector formats are written without a creation date (and SVG with a fixed id
salt), so a figure drawn again from the same data has the same bytes.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Dict, Iterable, Mapping, Tuple, Union

from ..exceptions import ParameterError
from ..validation import check_count, did_you_mean

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FIGURE_FORMATS", "DEFAULT_FORMATS", "DEFAULT_DPI", "DPI_RANGE", "FigureOutput", "figure_bytes",
           "figure_files", "figure_names"]

#: The formats a figure can be written in.
FIGURE_FORMATS = ("png", "pdf", "svg")
#: The formats written by default: a raster image to look at and a vector file for a paper.
DEFAULT_FORMATS = ("png", "pdf")
#: Resolution of the raster formats by default (dots per inch at the printed size of the figure).
DEFAULT_DPI = 300
#: The accepted resolutions (dpi), both ends included.
DPI_RANGE = (50, 1200)

#: Metadata keys that would make two renderings of the same figure differ (their date), per format.
_NO_DATE: Dict[str, Dict[str, Any]] = {"pdf": {"CreationDate": None, "ModDate": None}, "svg": {"Date": None}, "png": {}}


def _formats(value: Union[str, Iterable[str]]) -> Tuple[str, ...]:
    """``value`` (a comma list or a sequence of format names) as a tuple of distinct known formats."""
    items = value.split(",") if isinstance(value, str) else list(value)
    names = tuple(str(v).strip().lower().lstrip(".") for v in items)
    if not names or any(not n for n in names):
        raise ParameterError(f"formats must be a comma-separated list of {', '.join(FIGURE_FORMATS)}, "
                             f"got {value!r}")
    unknown = [n for n in names if n not in FIGURE_FORMATS]
    if unknown:
        raise ParameterError(f"formats must be among {', '.join(FIGURE_FORMATS)}, got {unknown[0]!r}"
                             f"{did_you_mean(unknown[0], FIGURE_FORMATS)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"formats must not repeat a format, got {value!r}")
    return names


@dataclass(frozen=True)
class FigureOutput:
    """The formats and the resolution of a result set's figures (checked: ParameterError naming the range).

    Parameters
    ----------
    formats : str or sequence of str
        Formats among :data:`FIGURE_FORMATS`, as a tuple or a comma list (``"png,pdf"``); default
        :data:`DEFAULT_FORMATS`.
    dpi : int
        Resolution of the raster formats in :data:`DPI_RANGE`; default :data:`DEFAULT_DPI`. The vector
        formats keep their vectors (their embedded images, e.g. a heat map's cells, at this dpi).
    """

    formats: Tuple[str, ...] = DEFAULT_FORMATS
    dpi: int = DEFAULT_DPI

    def __post_init__(self) -> None:
        object.__setattr__(self, "formats", _formats(self.formats))
        object.__setattr__(self, "dpi", check_count("dpi", self.dpi, *DPI_RANGE, text=True))


def figure_bytes(fig: "Figure", fmt: str = "png", dpi: int = DEFAULT_DPI) -> bytes:
    """Render matplotlib Figure ``fig`` in format ``fmt`` at ``dpi`` (no pyplot state involved).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    fmt : str
        One of :data:`FIGURE_FORMATS`.
    dpi : int
        Resolution of a raster format (in :data:`DPI_RANGE`).
    """
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out = FigureOutput((fmt,), dpi)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    with rc_context({"svg.hashsalt": "hipslip-casadi"}):  # the same ids in every rendering
        fig.savefig(buf, format=out.formats[0], dpi=out.dpi, metadata=_NO_DATE[out.formats[0]])
    return buf.getvalue()


def figure_names(stem: str, output: "FigureOutput | None" = None) -> Tuple[str, ...]:
    """The file names figure ``stem`` is written under (one per format of ``output``, default
    :class:`FigureOutput()`).

    Parameters
    ----------
    stem : str
        The file name without its extension (``"fig3"``).
    output : FigureOutput, optional
        The formats.
    """
    output = FigureOutput() if output is None else output
    return tuple(f"{stem}.{fmt}" for fmt in output.formats)


def figure_files(figures: Mapping[str, "Figure"], output: "FigureOutput | None" = None) -> Dict[str, bytes]:
    """Every figure in every format of ``output``: ``{"fig3.png": ..., "fig3.pdf": ..., ...}``.

    Parameters
    ----------
    figures : dict
        ``{file stem: matplotlib Figure}``: the figures by file name without its extension.
    output : FigureOutput, optional
        Formats and dpi (default :class:`FigureOutput()`: 300-dpi PNG and PDF).
    """
    output = FigureOutput() if output is None else output
    files: Dict[str, bytes] = {}
    for stem, fig in figures.items():
        if "." in stem:
            raise ParameterError(f"a figure is named by its file stem without extension, got {stem!r}")
        for fmt, name in zip(output.formats, figure_names(stem, output)):
            files[name] = figure_bytes(fig, fmt, output.dpi)
    return files
