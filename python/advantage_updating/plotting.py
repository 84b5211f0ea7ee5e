"""Figures 1 and 2 of the paper, drawn from the tidy tables of :mod:`.experiments`.

matplotlib is imported lazily (it is the ``plot`` extra); every function returns the figure
and, given ``path``, also saves it.

The figures are drawn for a page about 800 px wide: ``WIDTH`` inches saved at
``DPI`` (1200 px), panels in a grid of at most two columns with shared axes, no text
below 8 pt (11 px at 800 px). Where a figure aggregates seeds, its line is the median over
the seeds and its band the range over them (min to max); the legend says so and how many
seeds there are. A configuration that did not learn within its step budget is a cross on a
strip above its panel, labelled "not learned", never a point on the steps axis (with
"k/n" beside it when k of n seeds did not learn).
"""

from __future__ import annotations

import math
import os
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_figure1", "plot_figure2", "plot_lq_figure2"]

#: The width every figure is drawn at (inches), and the resolution it is saved at.
WIDTH = 8.0
DPI = 150
#: Height of one row of panels (inches).
_ROW = 2.9
_RC = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "figure.titlesize": 11.5,
}
_SMALL = 8

_STYLE = {
    "advantage_updating": {"label": "advantage updating", "color": "C0", "marker": "o"},
    "q_learning": {"label": "Q-learning", "color": "C3", "marker": "s"},
}
_BETA_STYLE = {"color": "C2", "marker": "^", "linestyle": ":"}
_STRIP = "not learned"


def _pyplot() -> Any:
    import matplotlib

    if os.environ.get("MPLBACKEND") is None and not _in_notebook():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _in_notebook() -> bool:
    try:
        from IPython import get_ipython

        return get_ipython() is not None
    except ImportError:
        return False


def _grid(
    panels: int, strip: int, row: float = _ROW
) -> tuple[Figure, list[Axes], list[Axes | None], Axes | None]:
    """A figure WIDTH wide with ``panels`` panels in at most two columns, sharing both axes;
    with ``strip`` > 0, a "not learned" strip of that many rows above each panel (sharing
    its x axis only). The spare cell of an odd grid is returned (switched off) to hold the
    legend."""
    plt = _pyplot()
    ncols = 1 if panels == 1 else 2
    nrows = math.ceil(panels / ncols)
    with plt.rc_context(_RC):
        fig = plt.figure(figsize=(WIDTH, row * nrows + 0.9), layout="constrained")
    grid = fig.add_gridspec(nrows, ncols)
    mains: list[Axes] = []
    strips: list[Axes | None] = []
    for i in range(panels):
        cell = grid[i // ncols, i % ncols]
        if strip:
            high = 0.13 * strip + 0.14  # inches: a row per learner, 9 pt apart
            sub = cell.subgridspec(2, 1, height_ratios=[high, row - high])
            s = fig.add_subplot(sub[0], label=_STRIP)
            a = fig.add_subplot(sub[1])
        else:
            s, a = None, fig.add_subplot(cell)
        if mains:
            a.sharex(mains[0])
            a.sharey(mains[0])
        if s is not None:
            s.sharex(a)
        mains.append(a)
        strips.append(s)
    spare = None
    if panels % ncols:
        spare = fig.add_subplot(grid[nrows - 1, ncols - 1])
        spare.axis("off")
    return fig, mains, strips, spare


def _outer(mains: Sequence[Axes], strips: Sequence[Axes | None], ylabel: str) -> None:
    """Tick labels and axis labels on the grid's outer edges only (the axes are shared)."""
    ncols = 1 if len(mains) == 1 else 2
    for i, ax in enumerate(mains):
        if i % ncols:
            ax.tick_params(labelleft=False)
        else:
            ax.set_ylabel(ylabel)
        if i + ncols < len(mains):
            ax.tick_params(labelbottom=False)
            ax.set_xlabel("")
        s = strips[i]
        if s is not None:
            s.tick_params(which="both", labelbottom=False, bottom=False, left=False)
            s.set_facecolor("0.94")
            s.grid(True, axis="x", alpha=0.4)
            for side in ("top", "right", "left", "bottom"):
                s.spines[side].set_visible(False)
            if i % ncols:
                s.tick_params(labelleft=False)


def _strip_rows(s: Axes, n: int, first_column: bool) -> None:
    s.set_ylim(-0.7, n - 0.3)
    s.set_yticks([(n - 1) / 2], [_STRIP] if first_column else [""], fontsize=_SMALL)


def _stats(rows: Sequence[dict[str, Any]], x: str) -> dict[float, tuple[list[float], int]]:
    """x -> (the steps of the seeds that learned, the number of seeds)."""
    out: dict[float, tuple[list[float], int]] = {}
    for r in rows:
        learned, n = out.get(r[x], ([], 0))
        if r["learned"]:
            learned = [*learned, float(r["steps_to_learn"])]
        out[r[x]] = (learned, n + 1)
    return dict(sorted(out.items()))


def _series(
    rows: Sequence[dict[str, Any]], x: str
) -> tuple[list[float], list[float], list[float], list[float], list[tuple[float, int, int]]]:
    """(x, median, min, max) over the seeds where every seed learned (NaN where one did not,
    so that lines break there), and (x, seeds not learned, seeds) where some did not."""
    xs, med, lo, hi, failed = [], [], [], [], []
    for k, (learned, n) in _stats(rows, x).items():
        xs.append(k)
        if len(learned) == n:
            med.append(float(statistics.median(learned)))
            lo.append(min(learned))
            hi.append(max(learned))
        else:
            med.append(math.nan)
            lo.append(math.nan)
            hi.append(math.nan)
            failed.append((k, n - len(learned), n))
    return xs, med, lo, hi, failed


def _draw(
    ax: Axes,
    strip: Axes | None,
    level: int,
    rows: Sequence[dict[str, Any]],
    x: str,
    style: dict[str, Any],
) -> None:
    """One learner: median line, min-max band, and crosses on row ``level`` of the strip."""
    xs, med, lo, hi, failed = _series(rows, x)
    line = {k: v for k, v in style.items() if k != "label"}
    ax.plot(xs, med, markersize=5, **line)
    if any(h > lo_ for lo_, h in zip(lo, hi, strict=True) if not math.isnan(h)):
        ax.fill_between(xs, lo, hi, color=style["color"], alpha=0.18, linewidth=0)
    if failed and strip is not None:
        fx = [f for f, _, _ in failed]
        strip.plot(
            fx,
            [level] * len(fx),
            linestyle="none",
            marker="x",
            markersize=7,
            markeredgewidth=1.8,
            color=style["color"],
        )
        for f, k, n in failed:
            if k < n:
                strip.annotate(
                    f"{k}/{n}",
                    (f, level),
                    xytext=(5, 0),
                    textcoords="offset points",
                    va="center",
                    fontsize=_SMALL,
                    color=style["color"],
                )


def _continuous(ax: Axes, rows: Sequence[dict[str, Any]], style: dict[str, Any], i: int) -> bool:
    """dt = 0: a dashed line at the median with its band; if a seed did not learn, a note
    in the panel's upper left corner (where Q-learning,
    slowest at small dt, is fastest). True if there was a dt = 0 row."""
    at = [r for r in rows if r["dt"] == 0]
    if not at:
        return False
    learned = [float(r["steps_to_learn"]) for r in at if r["learned"]]
    if len(learned) == len(at):
        ax.axhline(statistics.median(learned), color=style["color"], linestyle="--", lw=1.2)
        if max(learned) > min(learned):
            ax.axhspan(min(learned), max(learned), color=style["color"], alpha=0.1, lw=0)
    else:
        k = len(at) - len(learned)
        ax.text(
            0.02,
            0.97 - 0.085 * i,
            "dt = 0: not learned" + (f" ({k}/{len(at)})" if len(at) > 1 else ""),
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=_SMALL,
            color=style["color"],
        )
    return True


def _seeds_note(rows: Sequence[dict[str, Any]], x: str) -> str:
    """How many seeds each point aggregates, e.g. "5 seeds (2 at dt <= 3e-06)"."""
    per: dict[float, set[Any]] = {}
    for r in rows:
        per.setdefault(r[x], set()).add(r["seed"])
    counts = {k: len(v) for k, v in per.items()}
    most = max(counts.values(), default=1)
    note = f"{most} seeds" if most > 1 else "1 seed"
    fewer = [k for k, c in counts.items() if c < most]
    if fewer:
        few = "/".join(map(str, sorted({counts[k] for k in fewer})))
        name = "dt" if x == "dt" else "noise std"
        if all(counts[k] < most for k in counts if k <= max(fewer)):
            note += f" ({few} at {name} <= {max(fewer):g})"
        elif all(counts[k] < most for k in counts if k >= min(fewer)):
            note += f" ({few} at {name} >= {min(fewer):g})"
        else:
            note += f" ({few} at {len(fewer)} of the {len(counts)} values of {name})"
    return note


def _legend(
    fig: Figure,
    spare: Axes | None,
    learners: Sequence[dict[str, Any]],
    seeds: str,
    continuous: bool,
    failed: bool,
) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Line2D(
            [], [], markersize=5, **{k: v for k, v in s.items() if k != "label"}, label=s["label"]
        )
        for s in learners
    ]
    if continuous:
        handles.append(
            Line2D([], [], color="0.3", linestyle="--", lw=1.2, label="dt = 0 (continuous time)")
        )
    if seeds == "1 seed":
        handles.append(Line2D([], [], color="none", label="one seed: no spread to show"))
    else:
        text = f"line: median of {seeds};\nband: min to max over the seeds"
        handles.append(Patch(color="0.5", alpha=0.35, lw=0, label=text))
    if failed:
        handles.append(
            Line2D(
                [],
                [],
                color="0.3",
                linestyle="none",
                marker="x",
                markersize=7,
                markeredgewidth=1.8,
                label="not learned within the step budget\nat any rate (k/n: in k of n seeds)",
            )
        )
    if spare is not None:
        spare.legend(handles=handles, loc="center", frameon=False, fontsize=9)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncols=2, frameon=False, fontsize=9)


def _save(fig: Figure, path: str | os.PathLike[str] | None) -> Figure:
    if path is not None:
        fig.savefig(path, dpi=DPI)
    return fig


def _readings(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The readings of the greedy action in ``rows``, box first (rows without the column:
    the box reading, the only one before the column existed)."""
    found = {r.get("maximizer") or "box" for r in rows}
    return sorted(found, key=lambda m: (m != "box", m))


def _of(rows: Sequence[dict[str, Any]], reading: str) -> list[dict[str, Any]]:
    return [r for r in rows if (r.get("maximizer") or "box") == reading]


def _any_failed(rows: Sequence[dict[str, Any]]) -> bool:
    return any(not r["learned"] and r["dt"] > 0 for r in rows)


def _noise_axis(ax: Axes, levels: Sequence[float]) -> str:
    """Figure 1's x axis: a tick at every level run, unrotated, in one unit (10^-e of the
    smallest positive level); log, with 0 half a decade left of the smallest (symlog).
    Returns the unit's text for the axis label."""
    positive = [v for v in levels if v > 0]
    if not positive:
        ax.set_xticks(list(levels), [f"{v:g}" for v in levels])
        return ""
    e = math.floor(math.log10(min(positive)) + 1e-9)
    unit = 10.0**e
    if 0 in levels:
        # symlog: [0, linthresh] is linscale / (1 - 1/10) decades wide; half a decade here.
        ax.set_xscale("symlog", linthresh=min(positive), linscale=0.45)
    else:
        ax.set_xscale("log")
    ax.set_xticks(list(levels), [f"{v / unit:.4g}" for v in levels])
    ax.minorticks_off()
    low = -0.25 * min(positive) if 0 in levels else min(levels) / 1.3
    ax.set_xlim(low, max(levels) * 1.3)
    return "" if e == 0 else rf" ($\times 10^{{{e}}}$)"


def plot_figure1(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 1: time steps to learn against the std of the noise added to the reward.

    One panel per reading of the greedy action in ``rows``, side by side, sharing both axes.
    The median over the seeds with the range over them (min to max) as a band; a level at
    which an algorithm did not learn is a cross on the "not learned" strip above the panel.
    The noise axis has a tick at every level measured, in one unit, log with 0 at its left
    (symlog).
    """
    rows = [r for r in rows if r["figure"] in ("1", 1)]
    readings = _readings(rows)
    failed = _any_failed(rows)
    fig, axes, strips, spare = _grid(len(readings), strip=len(_STYLE) * failed)
    levels = sorted({r["reward_noise_std"] for r in rows})
    unit = ""
    for i, (ax, s, reading) in enumerate(zip(axes, strips, readings, strict=True)):
        these = _of(rows, reading)
        for level, (alg, style) in enumerate(_STYLE.items()):
            mine = [r for r in these if r["algorithm"] == alg]
            _draw(ax, s, level, mine, "reward_noise_std", style)
        if i == 0:
            unit = _noise_axis(ax, levels)
        if s is not None:
            _strip_rows(s, len(_STYLE), i == 0)
        ax.set_yscale("log")
        ax.grid(True, which="major", alpha=0.3)
        ax.set_xlabel(f"std of the noise added to each reward{unit}")
        (s or ax).set_title(f"{reading} reading")
    _outer(axes, strips, "time steps to learn")
    dt = sorted({r["dt"] for r in rows})
    fig.suptitle(f"Figure 1: learning with noisy reinforcement (dt = {', '.join(map(str, dt))})")
    _legend(fig, spare, list(_STYLE.values()), _seeds_note(rows, "reward_noise_std"), False, failed)
    return _save(fig, path)


def plot_figure2(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 2: time steps to learn against dt (log-log, dt shrinking to the right).

    One panel per reading of the greedy action in ``rows``, side by side, sharing both axes.
    The median over the seeds with the range over them (min to max) as a band; dt = 0
    (continuous time) as a dashed line with its band; a dt at which an algorithm did not
    learn at any rate is a cross on the "not learned" strip above the panel.
    """
    rows = [r for r in rows if r["figure"] in ("2", 2)]
    readings = _readings(rows)
    failed = _any_failed(rows)
    fig, axes, strips, spare = _grid(len(readings), strip=len(_STYLE) * failed)
    continuous = False
    for i, (ax, s, reading) in enumerate(zip(axes, strips, readings, strict=True)):
        these = _of(rows, reading)
        for level, (alg, style) in enumerate(_STYLE.items()):
            mine = [r for r in these if r["algorithm"] == alg]
            _draw(ax, s, level, [r for r in mine if r["dt"] > 0], "dt", style)
            continuous |= _continuous(ax, mine, style, level)
        if s is not None:
            _strip_rows(s, len(_STYLE), i == 0)
        _dt_axes(ax, i == 0, [r["dt"] for r in rows])
        (s or ax).set_title(f"{reading} reading")
    _outer(axes, strips, "time steps to learn")
    fig.suptitle("Figure 2: learning speed as the time step shrinks")
    seeds = _seeds_note([r for r in rows if r["dt"] > 0], "dt")
    _legend(fig, spare, list(_STYLE.values()), seeds, continuous, failed)
    return _save(fig, path)


def _dt_axes(ax: Axes, first: bool, dts: Sequence[float]) -> None:
    """Log-log, dt shrinking to the right; under two decades of dt, a tick at each dt run."""
    ax.set_xscale("log")
    ax.set_yscale("log")
    if first:
        ax.invert_xaxis()
        positive = sorted({d for d in dts if d > 0}, reverse=True)
        if positive and positive[0] / positive[-1] < 100:
            ax.set_xticks(positive, [f"{d:g}" for d in positive])
            ax.xaxis.set_minor_locator(_null_locator())
    ax.grid(True, which="major", alpha=0.3)
    ax.set_xlabel("time step dt (seconds)")


def _null_locator() -> Any:
    from matplotlib.ticker import NullLocator

    return NullLocator()


#: The series of the n-dimensional Figure 2 beyond the paper's two: each form of the update
#: (Baird 1995) of each algorithm, keyed (algorithm, method); the colour is the algorithm's
#: family, the marker and line the method.
_METHOD_STYLE = {
    ("advantage_updating", "residual"): {"color": "C0", "marker": "D", "linestyle": "--"},
    ("advantage_updating", "residual_gradient"): {"color": "C9", "marker": "v", "linestyle": "-."},
    ("q_learning", "residual"): {"color": "C3", "marker": "P", "linestyle": "--"},
    ("q_learning", "residual_gradient"): {"color": "C1", "marker": "v", "linestyle": "-."},
    ("advantage_learning", "direct"): {"color": "C4", "marker": "X"},
    ("advantage_learning", "residual"): {"color": "C4", "marker": "D", "linestyle": "--"},
    ("advantage_learning", "residual_gradient"): {"color": "C6", "marker": "v", "linestyle": "-."},
}
_ALGORITHM_NAMES = {
    "advantage_updating": "advantage updating",
    "q_learning": "Q-learning",
    "advantage_learning": "advantage learning",
}


def _lq_series(row: dict[str, Any]) -> tuple[str, float, str]:
    """A row's series: (algorithm, beta_ratio, method)."""
    return (row["algorithm"], row.get("beta_ratio", 1.0), row.get("method", "direct"))


def _best_phi(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows with the "residual" rows of each (system, algorithm, beta_ratio, k, dt,
    seed) reduced to the one of the phi that learned in the fewest steps (the first phi
    in ``rows`` among equals; if none learned, the first one's row)."""
    best: dict[tuple[Any, ...], dict[str, Any]] = {}
    out: list[dict[str, Any]] = []
    for r in rows:
        if r.get("method", "direct") != "residual":
            out.append(r)
            continue
        key = (r["system"], *_lq_series(r), r.get("k"), r["dt"], r["seed"])
        old = best.get(key)
        steps = r["steps_to_learn"] if r["learned"] else math.inf
        if old is None:
            best[key] = r
            out.append(r)
        elif steps < (old["steps_to_learn"] if old["learned"] else math.inf):
            out[out.index(old)] = r
            best[key] = r
    return out


def _lq_style(series: tuple[str, float, str]) -> dict[str, Any]:
    alg, ratio, method = series
    name = _ALGORITHM_NAMES.get(alg, alg)
    if method == "direct" and alg in _STYLE:
        if ratio == 1.0:
            return _STYLE[alg]
        return {**_BETA_STYLE, "label": f"{name}, beta = {ratio:g} alpha"}
    style = _METHOD_STYLE.get((alg, method), {"color": "C7", "marker": "."})
    label = name if method == "direct" else f"{name}, {method.replace('_', ' ')}"
    if method == "residual":
        label += " (best phi)"
    if ratio != 1.0:
        label += f", beta = {ratio:g} alpha"
    return {**style, "label": label}


def plot_lq_figure2(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 2 for n-dimensional systems: one panel per ``system`` of ``rows`` (the table
    of ``advantage_updating.lq``), two columns, sharing both axes, log-log, dt shrinking to
    the right. The median over seeds with the range over them (min to max) as a band; each
    (algorithm, ``beta_ratio``, ``method``) is a series of its own, "residual" at the phi
    that learned fastest at each dt and seed (the table has every phi); a dt at which a
    learner did not learn at any rate (within its ``max_steps``) is a cross on the "not
    learned" strip above the panel, and dt = 0 a dashed line where it learned (a note in
    the panel's corner where it did not)."""
    rows = _best_phi(rows)
    systems = list(dict.fromkeys(r["system"] for r in rows))
    order = list(_ALGORITHM_NAMES)
    methods = ("direct", "residual", "residual_gradient")
    learners = sorted(
        {_lq_series(r) for r in rows},
        key=lambda k: (
            order.index(k[0]) if k[0] in order else len(order),
            methods.index(k[2]) if k[2] in methods else len(methods),
            -k[1],
        ),
    )
    styles = [_lq_style(k) for k in learners]
    failed = _any_failed(rows)
    # Each learner adds a row to the strip: the panel grows with them, to keep its plot.
    row = 2.6 + 0.13 * len(learners) * failed
    fig, axes, strips, spare = _grid(len(systems), strip=len(learners) * failed, row=row)
    continuous = False
    for i, (ax, s, name) in enumerate(zip(axes, strips, systems, strict=True)):
        for level, (key, style) in enumerate(zip(learners, styles, strict=True)):
            these = [r for r in rows if r["system"] == name and _lq_series(r) == key]
            _draw(ax, s, level, [r for r in these if r["dt"] > 0], "dt", style)
            continuous |= _continuous(ax, these, style, level)
        if s is not None:
            _strip_rows(s, len(learners), i % 2 == 0)
        _dt_axes(ax, i == 0, [r["dt"] for r in rows])
        (s or ax).set_title(name)
    _outer(axes, strips, "time steps to learn")
    fig.suptitle("Figure 2 beyond the paper: n-dimensional systems (linear reading)")
    seeds = _seeds_note([r for r in rows if r["dt"] > 0], "dt")
    _legend(fig, spare, styles, seeds, continuous, failed)
    return _save(fig, path)


def _redraw(folder: str | os.PathLike[str]) -> list[Path]:
    """Redraws the PNGs of a results folder from the CSVs in it, with the same functions
    and arguments the runs that wrote them use; returns the PNGs written."""
    from advantage_updating import experiments
    from advantage_updating.experiments import deep

    plt = _pyplot()
    folder = Path(folder)
    written = []
    for name, draw in (("figure1", plot_figure1), ("figure2", plot_figure2)):
        if (folder / f"{name}.csv").exists():
            rows = experiments.read_csv(folder / f"{name}.csv")
            plt.close(draw(rows, folder / f"{name}.png"))
            written.append(folder / f"{name}.png")
    if (folder / "lq_figure2.csv").exists():
        rows = experiments.read_csv(folder / "lq_figure2.csv", experiments.LQ_COLUMNS)
        plt.close(plot_lq_figure2(rows, folder / "lq_figure2.png"))
        written.append(folder / "lq_figure2.png")
    if (folder / "deep.csv").exists():
        written += deep._plot_all(deep.read_csv(folder / "deep.csv"), folder)
    return written
