"""Figure 2 beyond the paper (advantage_updating.experiments.lq), its mean-field analysis
(advantage_updating.experiments.meanfield), and the n-dimensional systems in the
experiments' API."""

from __future__ import annotations

import csv
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from advantage_updating import (
    AdvantageUpdating,
    LinearQuadratic,
    QLearning,
    experiments,
)
from advantage_updating.experiments import LQ_COLUMNS, Case, lq, lq_system, meanfield
from advantage_updating.experiments.systems import _with_action_cost


def test_every_named_system_builds_and_the_r20_variant_keeps_its_action_in_the_box() -> None:
    for name in experiments.LQ_SYSTEMS:
        s = lq_system(name, 0.03)
        assert isinstance(s, LinearQuadratic) and s.dt == 0.03
    di = lq_system("double_integrator", 0.1)
    r20 = lq_system("double_integrator_r20", 0.1)
    np.testing.assert_array_equal(di.A, r20.A)
    np.testing.assert_array_equal(r20.R, [[20.0]])
    # Its largest |Kx| on the protocol's states [-1, 1]^2 is the row sum of |K|.
    for dt in (0.0, 0.003, 0.1, 1.0):
        assert np.abs(lq_system("double_integrator_r20", dt).K).sum() < 1.0
    assert np.abs(di.K).sum() > 1.0
    with pytest.raises(ValueError, match="system must be one of"):
        lq_system("pendulum", 0.1)


def test_the_random_system_in_the_box_is_the_one_its_rule_chooses() -> None:
    """``random_4x2_r5``: the first seed and then the smallest c of ``RANDOM_ACTION_COSTS``
    for which R = c I keeps -Kx in [-1, 1]^2 on [-1, 1]^4 (at dt = 0.1)."""

    def in_box(seed: int, c: float, dt: float = 0.1) -> bool:
        s = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=seed, dt=dt)
        return bool(np.abs(_with_action_cost(s, c).K).sum(axis=1).max() <= 1.0)

    costs = experiments.RANDOM_ACTION_COSTS
    first = next(seed for seed in range(30) if any(in_box(seed, c) for c in costs))
    assert (first, next(c for c in costs if in_box(first, c))) == (7, 5)
    chosen = lq_system("random_4x2_r5", 0.1)
    ref = LinearQuadratic.preset("random", n_states=4, n_actions=2, seed=7, dt=0.1)
    np.testing.assert_array_equal(chosen.A, ref.A)
    np.testing.assert_array_equal(chosen.R, 5 * np.eye(2))
    for dt in (0.0, 0.001, 0.1):
        assert np.abs(lq_system("random_4x2_r5", dt).K).sum(axis=1).max() <= 1.0


def test_make_learner_builds_the_n_dimensional_learners() -> None:
    au = experiments.make_learner(
        "au", 0.1, {"alpha": 0.2, "beta": 0.1}, system="double_integrator", maximizer="linear"
    )
    assert isinstance(au, AdvantageUpdating)
    assert (au.alpha, au.beta, au.omega) == (0.2, 0.1, 0.3)
    assert au.system.n_states == 2
    q = experiments.make_learner(
        "q", 0.1, 0.5, n_systems=7, system="random_4x2", seed=3, maximizer="linear"
    )
    assert isinstance(q, QLearning) and q.n_systems == 7 and q.seed == 3
    with pytest.raises(ValueError, match="divergence_bound must be None with a system"):
        experiments.make_learner("q", 0.1, 0.5, system="paper", divergence_bound=1e6)


def test_the_rate_search_runs_on_a_named_system() -> None:
    # The paper's system through the n-dimensional learners: both learn, as the 1-D ones do.
    for alg in experiments.ALGORITHMS:
        found = experiments.search_learning_rate(
            alg, 0.1, n_systems=20, tol=0.05, max_steps=20_000, system="paper", maximizer="linear"
        )
        assert found.rate is not None and found.steps is not None, found


def test_an_lq_table_round_trips_through_csv(tmp_path: Path) -> None:
    case = Case(
        "2",
        "q_learning",
        0.1,
        tol=0.05,
        n_systems=10,
        max_steps=5_000,
        rate=0.5,
        maximizer="linear",
        system="paper",
    )
    rows = experiments.run_cases([case], jobs=1)
    path = experiments.write_csv(rows, tmp_path / "t.csv", LQ_COLUMNS)
    back = experiments.read_csv(path, LQ_COLUMNS)
    assert back[0]["system"] == "paper"
    assert {k: v for k, v in back[0].items() if k != "seconds"} == {
        k: v for k, v in rows[0].items() if k != "seconds"
    }
    with pytest.raises(ValueError, match="the header must be the columns"):
        experiments.read_csv(path)  # the 1-D table has no system column
    # The 1-D table is unchanged: no system column.
    one_d = experiments.write_csv(rows, tmp_path / "one.csv")
    assert "system" not in one_d.read_text().splitlines()[0].split(",")


def test_a_1d_table_refuses_advantage_learning(tmp_path: Path) -> None:
    # The 1-D figures run the paper's two algorithms (PAPER_ALGORITHMS); an n-dimensional
    # table (LQ_COLUMNS) takes advantage learning.
    case = Case("2", "q_learning", 0.1, tol=0.05, n_systems=10, max_steps=2_000, rate=0.5)
    rows = experiments.run_cases([case], jobs=1)
    good = experiments.write_csv(rows, tmp_path / "good.csv")
    assert experiments.read_csv(good)[0]["algorithm"] == "q_learning"
    text = good.read_text().replace(",q_learning,", ",advantage_learning,")
    (tmp_path / "al.csv").write_text(text)
    with pytest.raises(ValueError, match=r"line 2, column 'algorithm': must be one of the paper"):
        experiments.read_csv(tmp_path / "al.csv")
    with pytest.raises(ValueError, match="algorithm must be one of the paper's algorithms"):
        experiments.write_csv([{**rows[0], "algorithm": "advantage_learning"}], tmp_path / "w.csv")
    lq_rows = [
        {
            **rows[0],
            "system": "paper",
            "algorithm": "advantage_learning",
            "beta_ratio": 1.0,
            "method": "direct",
            "phi": None,
            "k": 1.0,
        }
    ]
    back = experiments.read_csv(
        experiments.write_csv(lq_rows, tmp_path / "lq.csv", LQ_COLUMNS), LQ_COLUMNS
    )
    assert back[0]["algorithm"] == "advantage_learning"


# -- mean field ------------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.0, 1e-3, 0.1])
@pytest.mark.parametrize("name", ["paper", "double_integrator_r20"])
def test_the_optimum_is_a_fixed_point_where_the_box_does_not_bind(name: str, dt: float) -> None:
    s = lq_system(name, dt)
    for alg in experiments.ALGORITHMS:
        if alg != "advantage_updating" and dt == 0:
            continue
        w = meanfield.optimal_weights(s, alg)
        g = meanfield.expected_update(s, alg, w, n_samples=5_000)
        assert np.abs(g).max() < 1e-12 * max(1.0, np.abs(w).max()), (alg, g)


def test_away_from_the_optimum_the_expected_update_is_not_zero() -> None:
    s = lq_system("paper", 0.1)
    w = meanfield.optimal_weights(s, "au") * 1.1
    assert np.abs(meanfield.expected_update(s, "au", w, n_samples=5_000)).max() > 1e-3
    # Where the box binds, the optimum is not a fixed point.
    di = lq_system("double_integrator", 0.1)
    g = meanfield.expected_update(di, "q", meanfield.optimal_weights(di, "q"), n_samples=5_000)
    assert np.abs(g).max() > 1e-4


def _numpy_step(
    s: LinearQuadratic, w: np.ndarray, alpha: float, rng: np.random.Generator
) -> np.ndarray:
    """One of the paper's Q-learning time steps (eq. 7) for many learners that share the
    weights w, written out plainly: the mean of its change over the learners, per unit rate,
    estimates G(w) independently of meanfield's code."""
    n, m = s.n_states, s.n_actions
    k = 200_000
    x = rng.uniform(-1, 1, (k, n))
    explores = rng.uniform(size=k) < 0.5
    wq = meanfield.matrix_of(w, n + m)
    gain = np.linalg.solve(wq[n:, n:], wq[n:, :n])
    u = np.where(explores[:, None], rng.uniform(-1, 1, (k, m)), np.clip(-x @ gain.T, -1, 1))
    z = np.hstack([x, u])
    # The transition and reward from the system's own (Rust) step.
    xp, reward = s.step(x, u)
    zp = np.hstack([xp, np.clip(-xp @ gain.T, -1, 1)])
    q = lambda v: np.einsum("ni,ij,nj->n", v, wq, v)  # noqa: E731
    target = reward + s.step_discount * q(zp)
    i, j = np.triu_indices(n + m)
    new = w + alpha * ((target - q(z))[:, None] * (z[:, i] * z[:, j]))
    return (new - w).mean(axis=0) / alpha


def test_the_expected_update_matches_a_plain_average_of_q_learning_steps() -> None:
    s = lq_system("double_integrator_r20", 0.1)
    rng = np.random.default_rng(7)
    w = meanfield.optimal_weights(s, "q") + rng.normal(0, 0.05, 6)
    batches = np.array([_numpy_step(s, w, 1e-3, rng) for _ in range(5)])
    g = meanfield.expected_update(s, "q", w, n_samples=400_000, seed=1)
    # Two independent Monte Carlo estimates of one expectation: 5 batches of 2e5 samples
    # and one of 4e5. Their difference has the standard error std(batch) sqrt(1/5 + 1/2).
    se = batches.std(axis=0, ddof=1) * np.sqrt(1 / 5 + 1 / 2)
    assert np.all(se < 0.01 * np.abs(g).max()), (se, g)  # the comparison resolves G
    assert np.all(np.abs(g - batches.mean(axis=0)) < 5 * se), (g, batches.mean(axis=0), se)


def test_the_stability_verdicts() -> None:
    # The paper's system: both optima attract (so both learn it, as measured).
    for alg in experiments.ALGORITHMS:
        st = meanfield.stability(lq_system("paper", 0.1), alg, n_samples=20_000)
        assert st.stable and st.fixed_point_gain_error < 1e-9 and st.clipped_fraction == 0
    # The double integrator with R = 20: Q-learning's optimum attracts; advantage
    # updating's is a fixed point that repels (a complex pair with Re > 0), on two
    # independent samples and by the exact quadrature; with beta = alpha / 10 it attracts.
    s = lq_system("double_integrator_r20", 0.1)
    assert meanfield.stability(s, "q", n_samples=20_000).stable
    for seed in (0, 1):
        st = meanfield.stability(s, "au", n_samples=50_000, seed=seed, quadrature="monte_carlo")
        assert st.residual_at_optimum < 1e-12 and st.max_real_at_optimum > 0.015, st
        assert not st.stable
    st = meanfield.stability(s, "au")
    assert st.quadrature == "gauss" and st.max_real_at_optimum > 0.015 and not st.stable
    assert meanfield.stability(s, "au", {"beta": 0.1}, n_samples=50_000).stable
    # The preset double integrator: the box binds in a third of the states and moves the
    # fixed point of both algorithms off K by more than the criterion.
    di = lq_system("double_integrator", 0.1)
    st = meanfield.stability(di, "q", n_samples=20_000)
    assert 0.3 < st.clipped_fraction < 0.45 and st.fixed_point_gain_error > 0.1


def test_meanfield_refuses_bad_input() -> None:
    s = lq_system("paper", 0.1)
    with pytest.raises(ValueError, match="weights must be 4 finite numbers"):
        meanfield.expected_update(s, "au", [0.0, 1.0])
    with pytest.raises(ValueError, match="weights must be 3 finite numbers"):
        meanfield.expected_update(s, "q", [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="rates for advantage_updating take the keys"):
        meanfield.expected_update(s, "au", np.zeros(4), {"gamma": 1.0})
    with pytest.raises(ValueError, match="n_samples must be >= 1"):
        meanfield.stability(s, "q", n_samples=0)
    with pytest.raises(ValueError, match="algorithm must be one of"):
        meanfield.optimal_weights(s, "sarsa")


# -- the experiment and its command ----------------------------------------------------------


def test_the_cases_of_a_preset() -> None:
    p = lq.PRESETS["default"]
    chains = lq.figure2_cases(p)
    assert len(chains) == len(p.seeds) * sum(len(p.learners_of(s)) for s in p.systems)
    # Where the box binds only the paper's learners run (no learner's optimum is a fixed
    # point there); everywhere else every learner.
    for name in p.systems:
        mine = {c[0].method for c in chains if c[0].system == name}
        assert mine == ({"direct"} if name in p.paper_only else set(experiments.METHODS))
    assert set(p.paper_only) == set(lq.SYSTEMS) - set(lq.UNCLIPPED)
    assert {c[0].beta_ratio for c in chains} == {1.0, 0.1}
    assert {c[0].method for c in chains} == set(experiments.METHODS)
    assert {c[0].algorithm for c in chains} == set(experiments.ALGORITHMS)
    assert {c[0].phi for c in chains if c[0].method == "residual"} == set(lq.PHIS)
    for chain in chains:
        dts = [c.dt for c in chain]
        assert dts == sorted(dts, reverse=True)
        for c in chain:
            assert c.maximizer == "linear" and c.system in p.systems
            k = np.linalg.norm(lq_system(c.system, c.dt).K)
            assert c.tol == pytest.approx(p.rel_tol * k)
        if chain[0].algorithm == "advantage_updating":
            assert dts[-1] == 0.0


def _table(md: str, heading: str) -> list[list[str]]:
    part = md.split(f"## {heading}\n")[1].split("\n## ")[0]
    lines = [ln for ln in part.splitlines() if ln.startswith("| ") and "---" not in ln]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[1:]]


def test_the_command_writes_the_tables_the_figure_and_the_report(tmp_path: Path) -> None:
    out = tmp_path / "lq"
    done = subprocess.run(
        [sys.executable, "-m", "advantage_updating", "lq", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(lq.OUTPUTS)
    rows = experiments.read_csv(out / "lq_figure2.csv", LQ_COLUMNS)
    md = (out / "lq.md").read_text()
    assert "## Answer" in md and md.split("## Answer")[0] in done.stdout
    # Every steps cell of the report is its row of the CSV.
    part = md.split("## Steps to learn\n")[1].split("\n## ")[0]
    blocks = [b for b in part.split("\n\n") if b.startswith("| learner")]
    assert len(blocks) == len({r["system"] for r in rows})
    by_label = {v.label: v for v in lq.PRESETS["quick"].learners}
    seen = 0
    for block in blocks:
        header, _, *body = block.splitlines()
        dts = [float(c.strip().removeprefix("dt = ")) for c in header.strip("|").split("|")[2:]]
        for line in body:
            label, seed, *shown = (c.strip() for c in line.strip("|").split("|"))
            v = by_label[label]
            for dt, cell in zip(dts, shown, strict=True):
                found = [
                    r
                    for r in rows
                    if lq._label(r) == v.label and r["seed"] == int(seed) and r["dt"] == dt
                ]
                if cell == "-":
                    assert not found
                    continue
                (row,) = found
                seen += 1
                if row["learned"]:
                    assert cell == f"{row['steps_to_learn']:,} ({row['learning_rate']:g})"
                elif row["failure"] == "max_steps":
                    assert cell == f"not in {row['max_steps']:,}"
                else:
                    assert cell.startswith("diverged")
    assert seen == len(rows)
    with (out / "lq_stability.csv").open() as f:
        stab = list(csv.DictReader(f))
    assert len(stab) == len(lq.stability_rows(lq.PRESETS["quick"]))
    for row, line in zip(stab, _table(md, "Mean field (per unit rate)"), strict=True):
        assert line[0] == row["system"] and line[2] == row["variant"]
        assert line[5] == f"{float(row['max_real_at_optimum']):+.4f}"
    # The answer's numbers are the run's: Q-learning's steps at the last dt.
    q_last = [r for r in rows if lq._label(r) == "Q-learning" and r["learned"]][-1]
    assert f"(Q-learning {q_last['steps_to_learn']:,}: " in md
    assert re.search(r"in \d+ s wall on \d+ processes", md)


def test_the_command_refuses_an_output_that_is_a_file(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("keep")
    done = subprocess.run(
        [sys.executable, "-m", "advantage_updating", "lq", "--quick", "--out", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "is a file, not a folder" in done.stderr
    assert "Traceback" not in done.stderr and f.read_text() == "keep"


@pytest.mark.serial
def test_an_interrupted_run_keeps_the_old_results(tmp_path: Path) -> None:
    from test_interrupt import default_sigint

    out = tmp_path / "lq"
    out.mkdir()
    for name in lq.OUTPUTS:
        (out / name).write_text("old")
    proc = subprocess.Popen(
        [sys.executable, "-m", "advantage_updating", "lq", "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    assert proc.stderr is not None
    proc.stderr.readline()  # "lq: preset default; writing to ..."
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    proc.stderr.close()
    assert code == 143 and "terminated" in err and "Traceback" not in err, err
    assert sorted(p.name for p in out.iterdir()) == sorted(lq.OUTPUTS)
    assert all((out / name).read_text() == "old" for name in lq.OUTPUTS)


def test_beta_ratio_sets_advantage_updatings_value_rate() -> None:
    case = Case(
        "2",
        "au",
        0.1,
        tol=0.05,
        n_systems=10,
        max_steps=3_000,
        rate=0.3,
        maximizer="linear",
        system="paper",
        beta_ratio=0.1,
    )
    (row,) = experiments.run_cases([case], jobs=1)
    assert row["beta_ratio"] == 0.1
    # The same run by hand: alpha = omega = 0.3, beta = 0.03.
    by_hand = AdvantageUpdating(
        10, system=lq_system("paper", 0.1), alpha=0.3, beta=0.03, omega=0.3, maximizer="linear"
    ).learn(3_000, tol=0.05)
    assert row["steps_to_learn"] == (by_hand.steps if by_hand.learned else None)
    with pytest.raises(ValueError, match="beta_ratio must be 1 and method 'direct'"):
        experiments.run_cases([Case("2", "au", 0.1, beta_ratio=0.5)], jobs=1)
    with pytest.raises(ValueError, match="beta_ratio must be a finite number > 0"):
        experiments.run_cases([Case("2", "au", 0.1, system="paper", beta_ratio=0.0)], jobs=1)


def test_the_jacobian_and_the_fixed_point_are_the_ones_stability_reports() -> None:
    s = lq_system("double_integrator", 0.1)
    st = meanfield.stability(s, "q", n_samples=10_000)
    w, residual = meanfield.fixed_point(s, "q", n_samples=10_000)
    assert residual / max(1.0, np.abs(meanfield.optimal_weights(s, "q")).max()) == pytest.approx(
        st.fixed_point_residual, abs=1e-15
    )
    eig = np.linalg.eigvals(meanfield.jacobian(s, "q", w, n_samples=10_000))
    assert eig.real.max() == pytest.approx(st.max_real_at_fixed_point, rel=1e-9)
    # The gain of that fixed point, by hand.
    wq = meanfield.matrix_of(w, 3)
    gain = np.linalg.solve(wq[2:, 2:], wq[2:, :2])
    off = np.linalg.norm(gain - s.K) / np.linalg.norm(s.K)
    assert off == pytest.approx(st.fixed_point_gain_error, rel=1e-12)
    # weights_of and matrix_of are inverses, and A's weights give A* = z'Wz.
    m = meanfield.matrix_of(np.arange(1.0, 7.0), 3)
    np.testing.assert_array_equal(meanfield.weights_of(m), np.arange(1.0, 7.0))
