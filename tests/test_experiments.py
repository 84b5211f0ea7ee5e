"""The paper's experiments: the measurement, the rate search, the sweeps and the command."""

from __future__ import annotations

import csv
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from advantage_updating import experiments as ex

SMALL = {"n_systems": 20}


def test_steps_to_learn_measures_the_learners_criterion() -> None:
    steps = ex.steps_to_learn("advantage_updating", 0.1, rates=0.3, seed=1, **SMALL)
    assert steps is not None
    learner = ex.make_learner("advantage_updating", 0.1, 0.3, seed=1, **SMALL)
    # One step short of the measurement the criterion is not met; at it, it is.
    assert not learner.learn(steps - 1, tol=0.01).learned
    assert learner.policy_error >= 0.01
    result = learner.learn(1, tol=0.01)
    assert result.learned and learner.policy_error < 0.01
    # A budget too small gives None; so does a rate that diverges.
    assert ex.steps_to_learn("au", 0.1, rates=0.3, max_steps=steps - 1, seed=1, **SMALL) is None
    assert ex.steps_to_learn("q", 0.1, rates=30.0, seed=1, **SMALL) is None


@pytest.mark.parametrize(("algorithm", "digits"), [("advantage_updating", 1), ("q_learning", 2)])
def test_search_finds_the_exhaustive_optimum(algorithm: str, digits: int) -> None:
    # Oracle: every rate with `digits` significant digits on a window around the optimum,
    # each run to completion.
    dt = 0.3
    found = ex.search_learning_rate(algorithm, dt, seed=2, **SMALL)
    assert found.rate is not None and found.steps is not None
    unit = 10.0 ** (int(f"{found.rate:e}".split("e")[1]) - digits + 1)
    m = round(found.rate / unit)
    window = [k * unit for k in range(max(1, m - 15), m + 16)]
    exhaustive = {r: ex.steps_to_learn(algorithm, dt, rates=r, seed=2, **SMALL) for r in window}
    best = min((s, r) for r, s in exhaustive.items() if s is not None)
    assert found.steps == best[0]
    assert found.steps == exhaustive[min(window, key=lambda r: abs(r - found.rate))]
    # Every candidate that cannot learn stopped within a few times the best step count: the
    # whole search ran fewer steps than one candidate running out of max_steps would.
    assert found.steps_run < ex.default_max_steps(algorithm, dt)


@pytest.mark.parametrize(
    "kw",
    [
        {"algorithm": "q", "dt": 0.1, "max_steps": 30_000},
        {
            "algorithm": "au",
            "dt": 0.03,
            "max_steps": 5_000,
            "system": "paper_2x",
            "maximizer": "linear",
        },
        {
            "algorithm": "al",
            "dt": 0.1,
            "system": "double_integrator_r20",
            "max_steps": 6_000,
            "method": "residual",
            "phi": "auto",
            "maximizer": "linear",
        },
    ],
)
def test_search_continuing_paused_candidates_is_rerunning_them(monkeypatch, kw) -> None:
    # Oracle: the same search with nothing kept paused (every larger budget reruns its
    # candidate from step 0).
    from advantage_updating.experiments import rate_search

    kept = ex.search_learning_rate(seed=3, **SMALL, **kw)
    monkeypatch.setattr(rate_search, "PAUSED_SYSTEMS", 0)
    rerun = ex.search_learning_rate(seed=3, **SMALL, **kw)
    assert (kept.rate, kept.steps, kept.trials, kept.n_diverged) == (
        rerun.rate,
        rerun.steps,
        rerun.trials,
        rerun.n_diverged,
    )
    assert kept.steps_run <= rerun.steps_run


def test_search_reports_failure_honestly() -> None:
    found = ex.search_learning_rate("q", 0.1, reward_noise_std=1.0, max_steps=2_000, **SMALL)
    assert found.rate is None and found.steps is None and found.trials
    assert all(steps is None for _, steps in found.trials)


def test_advantage_updating_is_dt_invariant_and_q_learning_grows_like_one_over_dt() -> None:
    dts = (0.03, 0.003, 0.0003)
    rows = ex.figure2(dts=dts, continuous=True, jobs=1, **SMALL)
    au = {r["dt"]: r["steps_to_learn"] for r in rows if r["algorithm"] == "advantage_updating"}
    q = {r["dt"]: r["steps_to_learn"] for r in rows if r["algorithm"] == "q_learning"}
    assert all(r["learned"] for r in rows), rows
    # Advantage updating: the same number of steps at every dt, and at dt = 0.
    assert max(au.values()) / min(au.values()) < 1.5
    # Q-learning: steps * dt is about constant, i.e. each 10x smaller dt costs ~10x steps
    # (with 20 systems the measured step counts scatter by some 20%).
    per_time = [q[dt] * dt for dt in dts]
    assert max(per_time) / min(per_time) < 2, per_time
    assert 8 < q[0.0003] / q[0.003] < 12
    assert q[0.0003] / au[0.0003] > 100


def test_figure_tables_have_the_documented_columns() -> None:
    f1 = ex.figure1(dt=0.3, noise_levels=(0.0, 0.01), jobs=1, **SMALL)
    f2 = ex.figure2(dts=(0.3,), jobs=1, **SMALL)
    assert len(f1) == 4 and len(f2) == 3
    for row in f1 + f2:
        assert tuple(row) == ex.COLUMNS
    assert {r["figure"] for r in f1} == {"1"} and {r["figure"] for r in f2} == {"2"}
    assert {r["reward_noise_std"] for r in f1} == {0.0, 0.01}
    assert [r["dt"] for r in f2 if r["algorithm"] == "advantage_updating"] == [0.3, 0.0]


def test_tables_round_trip_through_csv(tmp_path) -> None:
    rows = ex.figure2(dts=(1.0,), continuous=False, jobs=1, **SMALL)
    rows.append({**rows[0], "steps_to_learn": None, "learned": False, "learning_rate": None})
    path = ex.write_csv(rows, tmp_path / "t.csv")
    with path.open() as f:
        assert next(csv.reader(f)) == list(ex.COLUMNS)
    assert ex.read_csv(path) == rows


def test_rows_rerun_from_their_recorded_seed_and_rate() -> None:
    (row,) = ex.run_cases([ex.Case("2", "q_learning", 0.1, seed=4, **SMALL)], jobs=1)
    again = ex.steps_to_learn(
        row["algorithm"], row["dt"], rates=row["learning_rate"], seed=row["seed"], **SMALL
    )
    assert again == row["steps_to_learn"]


def _strip_time(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_any_executor_gives_the_local_table() -> None:
    cases = ex.figure1_cases(dt=0.3, noise_levels=(0.0, 0.01), **SMALL)
    local = ex.run_cases(cases, jobs=2)
    with ThreadPoolExecutor(2) as pool:
        threaded = ex.run_cases(cases, executor=pool)
    assert _strip_time(local) == _strip_time(threaded) == _strip_time(ex.run_cases(cases, jobs=1))


def test_a_dask_cluster_gives_the_local_table() -> None:
    distributed = pytest.importorskip("distributed")
    cases = ex.figure2_cases(dts=(0.3, 0.1), **SMALL)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = ex.run_cases(cases, executor=client.get_executor())
    assert _strip_time(remote) == _strip_time(ex.run_cases(cases, jobs=1))


def test_rates_name_each_rate_or_set_them_all() -> None:
    au = ex.make_learner("advantage_updating", 0.1, {"alpha": 0.5, "omega": 0.2})
    assert (au.alpha, au.beta, au.omega) == (0.5, 0.3, 0.2)  # beta keeps its default
    q = ex.make_learner("q", 0.1, 0.7)
    assert q.alpha == 0.7
    one = ex.steps_to_learn("au", 0.3, rates=0.4, seed=3, **SMALL)
    every = {"alpha": 0.4, "beta": 0.4, "omega": 0.4}
    same = ex.steps_to_learn("au", 0.3, rates=every, seed=3, **SMALL)
    assert one == same is not None
    with pytest.raises(ValueError, match="rates"):
        ex.make_learner("q", 0.1, {"beta": 0.1})
    with pytest.raises(ValueError, match="rates"):
        ex.make_learner("au", 0.1, {})


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="algorithm"):
        ex.steps_to_learn("sarsa", 0.1)
    with pytest.raises(ValueError, match="digits"):
        ex.search_learning_rate("q", 0.1, digits=0)
    with pytest.raises(ValueError, match="dt"):
        ex.steps_to_learn("q", -0.1)
    with pytest.raises(ValueError, match="continuous"):
        ex.steps_to_learn("q", 0.0)


def test_the_command_reproduces_quickly_end_to_end(tmp_path) -> None:
    out = tmp_path / "results"
    proc = subprocess.run(
        [sys.executable, "-m", "advantage_updating", "reproduce", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("figure1.csv", "figure2.csv", "figure1.png", "figure2.png", "report.md"):
        assert (out / name).stat().st_size > 0, name
    rows = ex.read_csv(out / "figure2.csv")
    assert {r["algorithm"] for r in rows} == set(ex.PAPER_ALGORITHMS)
    report = (out / "report.md").read_text()
    assert "216" in report and "160,000" in report and "10/dt" in report
