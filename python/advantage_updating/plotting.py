"""Figures 1 and 2 of the paper, drawn from the tidy tables of :mod:`.experiments`.

matplotlib is imported lazily (it is the ``plot`` extra); both functions return the figure
and, given ``path``, also save it.
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_figure1", "plot_figure2", "plot_lq_figure2"]

_STYLE = {
    "advantage_updating": {"label": "advantage updating", "color": "C0", "marker": "o"},
    "q_learning": {"label": "Q-learning", "color": "C3", "marker": "s"},
}


def _figure(panels: int = 1) -> tuple[Figure, list[Any]]:
    import matplotlib

    if os.environ.get("MPLBACKEND") is None and not _in_notebook():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, panels, figsize=(6.0 * panels, 4.4), layout="constrained", sharey=True, squeeze=False
    )
    return fig, list(axes[0])


def _readings(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The readings of the greedy action in ``rows``, box first (rows without the column:
    the box reading, the only one before the column existed)."""
    found = {r.get("maximizer") or "box" for r in rows}
    return sorted(found, key=lambda m: (m != "box", m))


def _of(rows: Sequence[dict[str, Any]], reading: str) -> list[dict[str, Any]]:
    return [r for r in rows if (r.get("maximizer") or "box") == reading]


def _in_notebook() -> bool:
    try:
        from IPython import get_ipython

        return get_ipython() is not None
    except ImportError:
        return False


def _series(
    rows: Sequence[dict[str, Any]], algorithm: str, x: str
) -> tuple[list[float], list[float], list[float]]:
    """(x, median steps over seeds) where every seed learned, and the x where some did not."""
    groups: dict[float, list[Any]] = {}
    for r in rows:
        if r["algorithm"] == algorithm:
            groups.setdefault(r[x], []).append(r["steps_to_learn"] if r["learned"] else None)
    xs, ys, failed = [], [], []
    for k in sorted(groups):
        v = groups[k]
        if any(s is None for s in v):
            failed.append(k)
        else:
            xs.append(k)
            ys.append(float(statistics.median(v)))
    return xs, ys, failed


def _plot(ax: Any, rows: Sequence[dict[str, Any]], x: str) -> None:
    """Both algorithms' medians, and a cross on the top edge where one did not learn."""
    series = {alg: _series(rows, alg, x) for alg in _STYLE}
    top = max((max(ys) for _, ys, _ in series.values() if ys), default=1.0) * 2
    for alg, style in _STYLE.items():
        xs, ys, failed = series[alg]
        ax.plot(xs, ys, **style)
        if failed:
            ax.plot(
                failed,
                [top] * len(failed),
                linestyle="none",
                marker="x",
                color=style["color"],
                label=f"{style['label']}: did not learn",
            )


def _finish(fig: Figure, axes: list[Any], path: str | os.PathLike[str] | None) -> Figure:
    for ax in axes:
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize="small")
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def plot_figure1(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 1: time steps to learn against the std of the noise added to the reward.

    One panel per reading of the greedy action in ``rows``. Medians over the seeds; a cross
    on the top edge marks a noise level at which an algorithm did not learn. The noise axis
    is linear near 0 (symlog), log beyond, with a tick at every level measured.
    """
    rows = [r for r in rows if r["figure"] in ("1", 1)]
    readings = _readings(rows)
    fig, axes = _figure(len(readings))
    levels = sorted({r["reward_noise_std"] for r in rows})
    for ax, reading in zip(axes, readings, strict=True):
        _plot(ax, _of(rows, reading), "reward_noise_std")
        if 0 in levels:
            ax.set_xscale("symlog", linthresh=min([v for v in levels if v > 0] or [1.0]))
        else:
            ax.set_xscale("log")
        ax.set_xticks(levels, [f"{v:g}" for v in levels], rotation=45, fontsize="small")
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_xlabel("std of the noise added to each reward")
        ax.set_title(f"{reading} reading")
    axes[0].set_ylabel("time steps to learn")
    dt = sorted({r["dt"] for r in rows})
    fig.suptitle(f"Figure 1: learning with noisy reinforcement (dt = {', '.join(map(str, dt))})")
    return _finish(fig, axes, path)


def plot_figure2(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 2: time steps to learn against dt (log-log, dt shrinking to the right).

    One panel per reading of the greedy action in ``rows``. Medians over seeds; dt = 0
    (continuous time) as a dashed line; a cross on the top edge marks a dt at which an
    algorithm did not learn at any rate.
    """
    rows = [r for r in rows if r["figure"] in ("2", 2)]
    readings = _readings(rows)
    fig, axes = _figure(len(readings))
    for ax, reading in zip(axes, readings, strict=True):
        _figure2_panel(ax, _of(rows, reading), f"{reading} reading")
    axes[0].set_ylabel("time steps to learn")
    fig.suptitle("Figure 2: learning speed as the time step shrinks")
    return _finish(fig, axes, path)


def plot_lq_figure2(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str] | None = None
) -> Figure:
    """Figure 2 for n-dimensional systems: one panel per ``system`` of ``rows`` (the table
    of ``advantage_updating.lq``), log-log, dt shrinking to the right. Medians over seeds;
    advantage updating at each ``beta_ratio`` is a series of its own; a dt at which a
    learner did not learn at any rate is a cross at the step budget it ran out of (its
    ``max_steps``), and dt = 0 (advantage updating) a dashed line where it learned."""
    systems = list(dict.fromkeys(r["system"] for r in rows))
    fig, axes = _figure(len(systems))
    learners = sorted(
        {(r["algorithm"], r.get("beta_ratio", 1.0)) for r in rows},
        key=lambda k: (k[0] != "advantage_updating", -k[1]),
    )
    extra = {"marker": "^", "color": "C2", "linestyle": ":"}
    for ax, name in zip(axes, systems, strict=True):
        for alg, ratio in learners:
            style = (
                _STYLE[alg]
                if ratio == 1.0
                else {**extra, "label": f"advantage updating, beta = {ratio:g} alpha"}
            )
            these = [
                r
                for r in rows
                if r["system"] == name
                and r["algorithm"] == alg
                and r.get("beta_ratio", 1.0) == ratio
            ]
            xs, ys, failed = _series([r for r in these if r["dt"] > 0], alg, "dt")
            if xs:
                ax.plot(xs, ys, **style)
            if failed:
                budget = {r["dt"]: r["max_steps"] for r in these}
                ax.plot(
                    failed,
                    [budget[dt] for dt in failed],
                    linestyle="none",
                    marker="x" if ratio == 1.0 else "+",
                    markersize=9,
                    color=style["color"],
                    label=f"{style['label']}: not learned within (budget)",
                )
            _, y0, _ = _series([r for r in these if r["dt"] == 0], alg, "dt")
            if y0:
                ax.axhline(y0[0], color=style["color"], linestyle="--", linewidth=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.invert_xaxis()
        ax.set_xlabel("time step dt (seconds)")
        ax.set_title(name)
    axes[0].set_ylabel("time steps to learn")
    fig.suptitle("Figure 2 beyond the paper: n-dimensional systems (linear reading)")
    return _finish(fig, axes, path)


def _figure2_panel(ax: Any, these: Sequence[dict[str, Any]], title: str) -> None:
    _plot(ax, [r for r in these if r["dt"] > 0], "dt")
    for alg, style in _STYLE.items():
        _, ys, _ = _series([r for r in these if r["dt"] == 0], alg, "dt")
        if ys:
            ax.axhline(
                ys[0],
                color=style["color"],
                linestyle="--",
                linewidth=1,
                label=f"{style['label']}, dt = 0 (continuous time)",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.set_xlabel("time step dt (seconds)")
    ax.set_title(title)
