"""Figures, drawn on matplotlib ``Figure`` objects (no pyplot global state)."""

from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["percent_work_figure"]

_STYLES = ["-o", "--s", "-.^", ":d"]


def percent_work_figure(panels, *, xlabel, title):
    """Two-panel figure of % positive work against a condition axis, like Figs 3-5 of the paper.

    Parameters
    ----------
    panels : sequence of dict
        One dict per panel with ``title``, ``x`` (list of x values),
        ``series`` ({label: list of % positive work}), ``paper``
        ({label: list of the paper's values}, optional), and ``experiment``
        ((mean list, sd list)).
    xlabel, title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, len(panels), sharey=True)
    for ax, panel, letter in zip(axes, panels, "ABCD"):
        x = panel["x"]
        for (label, y), style in zip(panel["series"].items(), _STYLES):
            line = ax.plot(x, y, style, label=f"model, {label}")[0]
            paper = panel.get("paper", {}).get(label)
            if paper is not None:
                ax.plot(x, paper, "x", color=line.get_color(), ms=7, label=f"paper, {label}")
        mean, sd = panel["experiment"]
        ax.errorbar(x, mean, yerr=sd, fmt="ks", mfc="white", capsize=4, label="metabolic cost (Teunissen 2007)")
        ax.set_title(f"({letter}) {panel['title']}")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_ylabel("% of the 100/100 condition")
    fig.suptitle(title)
    return fig
