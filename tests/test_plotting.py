"""The figures read at the docs site's width (~800 px): a grid of at most two columns, no
text below 10 px when the figure is scaled to 800 px, panels at least 300 px wide; they show
the spread over seeds as a band from the min to the max; and a configuration that did not
learn is a cross on the "not learned" strip, never a point on the steps axis."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any

import pytest

pytest.importorskip("matplotlib")

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.text import Text

from advantage_updating import plotting
from advantage_updating.experiments import deep

SHOWN = 800  # px: the docs' content width, about


@pytest.fixture(autouse=True)
def _close() -> Iterator[None]:
    yield
    plt.close("all")


def _row(figure: str, alg: str, x: str, v: float, seed: int, steps: int | None, **kw: Any):
    row = {
        "figure": figure,
        "algorithm": alg,
        "maximizer": kw.pop("maximizer", "box"),
        "dt": 0.1,
        "reward_noise_std": 0.0,
        "seed": seed,
        "steps_to_learn": steps,
        "learned": steps is not None,
        "max_steps": 50_000,
        "failure": None if steps is not None else "max_steps",
    }
    row[x] = v
    row.update(kw)
    return row


def _rows(figure: str, x: str, values: list[float]) -> list[dict[str, Any]]:
    """Three seeds, both readings; Q-learning learns nowhere at the last value, and in one
    of three seeds at the one before it; advantage updating learns everywhere, with spread."""
    rows = []
    for reading in ("box", "linear"):
        for seed in range(3):
            for i, v in enumerate(values):
                au = 200 + 10 * seed + 5 * i
                q = 200 * 3**i + 50 * seed
                if i == len(values) - 1 or (i == len(values) - 2 and seed == 0):
                    q = None
                rows.append(_row(figure, "advantage_updating", x, v, seed, au, maximizer=reading))
                rows.append(_row(figure, "q_learning", x, v, seed, q, maximizer=reading))
            if figure == "2":
                rows.append(
                    _row("2", "advantage_updating", "dt", 0.0, seed, 190 + seed, maximizer=reading)
                )
    return rows


def _lq_rows() -> list[dict[str, Any]]:
    rows = []
    for system in ("a", "b", "c"):
        for seed in range(2):
            for dt in (0.1, 0.01, 0.001, 0.0):
                for alg, ratio in (
                    ("advantage_updating", 1.0),
                    ("advantage_updating", 0.1),
                    ("q_learning", 1.0),
                ):
                    if alg == "q_learning" and dt == 0:
                        continue
                    steps = None if system == "c" else int(1000 / max(dt, 1e-3)) + seed
                    rows.append(
                        _row("2", alg, "dt", dt, seed, steps, system=system, beta_ratio=ratio)
                    )
    return rows


def _deep_rows() -> list[dict[str, Any]]:
    rows = []
    for algo in ("dau", "ddpg", "sac"):
        for dt in (0.1, 0.01):
            for seed in range(2):
                for k, t in enumerate((10.0, 20.0)):
                    rows.append(
                        {
                            "env": "lqr",
                            "algorithm": algo,
                            "dt": dt,
                            "seed": seed,
                            "steps": int(t / dt),
                            "time": t,
                            "gain": 0.9 - 0.1 * seed,
                            "k1": 0.92,
                            "return_ratio": 1.0 + seed + k,
                        }
                    )
    return rows


FIGURES = {
    "figure1": lambda: plotting.plot_figure1(
        _rows("1", "reward_noise_std", [0.0, 0.001, 0.01, 0.03])
    ),
    "figure2": lambda: plotting.plot_figure2(_rows("2", "dt", [1.0, 0.1, 0.01, 0.001])),
    "lq_figure2": lambda: plotting.plot_lq_figure2(_lq_rows()),
    "deep_curves": lambda: deep.plot_curves(_deep_rows(), "lqr"),
    "deep_final": lambda: deep.plot_final(_deep_rows()),
}


def _main_axes(fig: Figure) -> list[Any]:
    return [ax for ax in fig.axes if ax.get_label() != "not learned" and ax.axison]


def _strips(fig: Figure) -> list[Any]:
    return [ax for ax in fig.axes if ax.get_label() == "not learned"]


@pytest.mark.parametrize("name", list(FIGURES))
def test_every_figure_reads_at_800_px(name: str) -> None:
    fig = FIGURES[name]()
    width, height = fig.get_size_inches()
    scale = SHOWN / (width * fig.dpi)  # the page's px per figure px
    fig.canvas.draw()
    # Not a row of panels: at most two columns, and not a strip.
    assert height / width > 0.4, name
    mains = _main_axes(fig)
    columns = {round(ax.get_position().x0, 2) for ax in mains}
    assert len(columns) <= 2, name
    for ax in mains:
        assert ax.get_position().width * SHOWN >= 300, (name, ax.get_title())
    texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    assert texts
    for t in texts:
        px = t.get_fontsize() * fig.dpi / 72 * scale
        assert px >= 10, (name, t.get_text(), px)
    # Saved at the module's width and resolution.
    assert width == plotting.WIDTH
    assert fig.dpi * width * scale == pytest.approx(SHOWN)


def test_the_saved_figure_is_1200_px_wide(tmp_path: Any) -> None:
    from PIL import Image

    path = tmp_path / "f.png"
    plotting.plot_figure2(_rows("2", "dt", [1.0, 0.1, 0.01]), path)
    with Image.open(path) as im:
        w, h = im.size
    assert w == plotting.WIDTH * plotting.DPI == 1200
    assert 500 < h < 1200


def _band(ax: Any, color: str) -> list[tuple[float, float]]:
    """The (x, y) vertices of the bands drawn in ``color``."""
    from matplotlib.colors import to_rgba

    out = []
    for c in ax.collections:
        if isinstance(c, PolyCollection) and tuple(c.get_facecolor()[0][:3]) == to_rgba(color)[:3]:
            for p in c.get_paths():
                out += [tuple(v) for v in p.vertices]
    return out


def test_figure2_draws_the_median_and_the_range_over_the_seeds() -> None:
    rows = _rows("2", "dt", [1.0, 0.1, 0.01, 0.001])
    fig = plotting.plot_figure2(rows)
    box = _main_axes(fig)[0]
    # Advantage updating at dt = 0.1 (i = 1): seeds 205, 215, 225.
    line = next(ln for ln in box.get_lines() if ln.get_color() == "C0" and len(ln.get_xdata()))
    x, y = list(line.get_xdata()), list(line.get_ydata())
    assert y[x.index(0.1)] == 215
    ys = [v for u, v in _band(box, "C0") if u == pytest.approx(0.1)]
    assert min(ys) == pytest.approx(205) and max(ys) == pytest.approx(225)
    # The legend says what the band is and over how many seeds.
    legend = " ".join(t.get_text() for leg in fig.legends for t in leg.get_texts())
    assert "median of 3 seeds" in legend and "min to max" in legend


@pytest.mark.parametrize("which", ["figure1", "figure2", "lq"])
def test_not_learned_is_on_the_strip_never_at_a_steps_value(which: str) -> None:
    if which == "lq":
        rows = _lq_rows()
        fig = plotting.plot_lq_figure2(rows)
        failed_x = {0.1, 0.01, 0.001}
    else:
        values = [0.0, 0.001, 0.01, 0.03] if which == "figure1" else [1.0, 0.1, 0.01, 0.001]
        rows = _rows(which[-1], "reward_noise_std" if which == "figure1" else "dt", values)
        draw = plotting.plot_figure1 if which == "figure1" else plotting.plot_figure2
        fig = draw(rows)
        failed_x = {values[-2], values[-1]}  # Q-learning: 1 of 3 seeds, then all
    strips = _strips(fig)
    mains = _main_axes(fig)
    assert strips and len(strips) == len(mains)
    for s, ax in zip(strips, mains, strict=True):
        # The strip has its own y (rows of learners), shares x with the panel.
        assert not s.get_shared_y_axes().joined(s, ax)
        assert s.get_shared_x_axes().joined(s, ax)
    assert [t.get_text() for t in strips[0].get_yticklabels()] == ["not learned"]
    crosses = {
        float(v)
        for s in strips
        for ln in s.get_lines()
        if ln.get_marker() == "x"
        for v in ln.get_xdata()
    }
    assert failed_x <= crosses
    # In the panels, nothing is drawn at an x where the learner failed: its line has a gap
    # (NaN) there, and no point of it sits at a made-up height (the budget, the top).
    for ax in mains[2:] if which == "lq" else mains:  # lq: system "c" learns nowhere
        for ln in ax.get_lines():
            if ln.get_color() != "C3" or ln.get_linestyle() == "--":
                continue
            for u, v in zip(ln.get_xdata(), ln.get_ydata(), strict=True):
                if u in failed_x:
                    assert math.isnan(v), (which, u, v)
        assert not any(ln.get_marker() == "x" for ln in ax.get_lines())
    if which != "lq":
        # 1 of 3 seeds did not learn: the cross says so.
        labels = {t.get_text() for s in strips for t in s.texts}
        assert "1/3" in labels


def test_lq_figure2_puts_five_systems_in_two_columns_and_the_legend_in_the_spare_cell() -> None:
    rows = [dict(r, system=name) for name in "vwxyz" for r in _lq_rows() if r["system"] == "a"]
    fig = plotting.plot_lq_figure2(rows)
    mains = _main_axes(fig)
    assert len(mains) == 5
    assert len({round(ax.get_position().x0, 2) for ax in mains}) == 2
    assert len({round(ax.get_position().y0, 2) for ax in mains}) == 3
    spare = [ax for ax in fig.axes if not ax.axison and ax.get_legend() is not None]
    assert len(spare) == 1
    # One seed per point here: no band, and the legend says there is no spread to show.
    rows1 = [r for r in rows if r["seed"] == 0]
    fig1 = plotting.plot_lq_figure2(rows1)
    texts = [
        t.get_text() for ax in fig1.axes if ax.get_legend() for t in ax.get_legend().get_texts()
    ]
    assert "one seed: no spread to show" in texts


def test_figure1_ticks_are_the_levels_run_unrotated_in_one_unit() -> None:
    levels = [0.0, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03]
    fig = plotting.plot_figure1(_rows("1", "reward_noise_std", levels))
    fig.canvas.draw()
    ax = _main_axes(fig)[0]
    assert list(ax.get_xticks()) == pytest.approx(levels)
    labels = ax.get_xticklabels()
    assert [t.get_text() for t in labels] == ["0", "1", "2", "3", "5", "10", "20", "30"]
    assert all(t.get_rotation() == 0 for t in labels)
    assert "10^{-3}" in ax.get_xlabel()
    assert ax.get_xscale() == "symlog"
    # The labels do not overlap at the figure's width.
    boxes = [t.get_window_extent() for t in labels]
    for a, b in itertools.pairwise(boxes):
        assert a.x1 < b.x0


def test_figure2_with_fewer_seeds_at_small_dt_says_so() -> None:
    rows = _rows("2", "dt", [1.0, 0.1, 0.01, 0.001])
    rows += [
        _row("2", alg, "dt", 1e-4, seed, 300, maximizer=m)
        for seed in range(2)
        for alg in ("advantage_updating", "q_learning")
        for m in ("box", "linear")
    ]
    fig = plotting.plot_figure2(rows)
    legend = " ".join(t.get_text() for leg in fig.legends for t in leg.get_texts())
    assert "median of 3 seeds (2 at dt <= 0.0001)" in legend


def test_the_deep_curves_show_the_mean_and_the_range_of_the_seeds() -> None:
    fig = deep.plot_curves(_deep_rows(), "lqr")
    ax = _main_axes(fig)[0]  # DAU
    lines = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
    # return_ratio: seed 0 -> 1 + k, seed 1 -> 2 + k: mean 1.5 + k, band [1 + k, 2 + k].
    assert list(lines[0].get_ydata()) == pytest.approx([1.5, 2.5])
    polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
    ys = [v for c in polys[:1] for p in c.get_paths() for v in p.vertices[:, 1]]
    assert min(ys) == pytest.approx(1.0) and max(ys) == pytest.approx(3.0)
    texts = [
        t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
    ]
    assert "line: mean of 2 seeds; band: min to max" in texts


def test_redraw_rewrites_the_pngs_of_a_results_folder(tmp_path: Any) -> None:
    from advantage_updating import experiments

    rows = _rows("1", "reward_noise_std", [0.0, 0.01])
    for r in rows:
        r.update(
            learning_rate=0.5,
            n_diverged=0,
            gamma=0.9,
            tol=0.01,
            n_systems=100,
            divergence_bound=None,
            search="grid",
            candidates_tried=1,
            trials="",
            seconds=0.0,
        )
    experiments.write_csv(rows, tmp_path / "figure1.csv")
    written = plotting._redraw(tmp_path)
    assert written == [tmp_path / "figure1.png"]
    assert (tmp_path / "figure1.png").stat().st_size > 0
