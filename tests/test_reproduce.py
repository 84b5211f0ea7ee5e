"""The reproduction: both readings, bracketed searches, the report's numbers, the results
folder, interruption, and the command line's handling of user mistakes."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_interrupt import default_sigint

from advantage_updating import experiments as ex
from advantage_updating.experiments import _pool as pool
from advantage_updating.experiments import reproduce as rp

SMALL = {"n_systems": 20}


def _cli(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "advantage_updating", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


# --- Both readings in the experiments ---


def test_both_readings_reach_every_table_and_differ_where_the_paper_is_ambiguous() -> None:
    rows = ex.figure2(dts=(0.3, 1e-5), continuous=False, maximizer="both", jobs=1, **SMALL)
    assert {r["maximizer"] for r in rows} == {"box", "linear"}
    q = {(r["maximizer"], r["dt"]): r for r in rows if r["algorithm"] == "q_learning"}
    # At dt = 1e-5 only the linear reading lets Q-learning learn.
    assert q["linear", 1e-5]["learned"] and q["linear", 1e-5]["n_diverged"] == 0
    assert not q["box", 1e-5]["learned"] and q["box", 1e-5]["failure"] is not None
    for r in rows:
        if r["learned"]:  # each row reruns from its recorded reading, seed and rate
            again = ex.steps_to_learn(
                r["algorithm"],
                r["dt"],
                rates=r["learning_rate"],
                seed=r["seed"],
                maximizer=r["maximizer"],
                **SMALL,
            )
            assert again == r["steps_to_learn"]
    with pytest.raises(ValueError, match="maximizer"):
        ex.figure1_cases(maximizer="max")


def test_a_bracketed_search_grows_its_window_to_the_optimum() -> None:
    full = ex.search_learning_rate("q", 0.3, seed=2, **SMALL)
    assert full.method == "grid" and full.rate is not None
    # Started far below the optimum, the window grows until the best rate is inside it.
    around = ex.search_learning_rate("q", 0.3, seed=2, around=full.rate / 2.5, **SMALL)
    assert around.method.startswith("around") and around.steps == full.steps
    # Started at the optimum, it pays for far fewer runs than the whole search.
    near = ex.search_learning_rate("q", 0.3, seed=2, around=full.rate, **SMALL)
    assert near.steps == full.steps and len(near.trials) < len(full.trials)
    with pytest.raises(ValueError, match="around"):
        ex.search_learning_rate("q", 0.3, around=-1.0)


def test_a_chain_brackets_each_search_from_the_previous_optimum() -> None:
    chain = [ex.Case("2", "q_learning", dt, maximizer="linear", **SMALL) for dt in (1e-3, 3e-4)]
    first, second = ex.run_cases([chain], jobs=1)
    assert first["search"] == "grid"
    assert second["search"] == f"around {first['learning_rate']:g}"
    alone = ex.run_cases([chain[1]], jobs=1)[0]
    assert alone["search"] == "grid" and second["learned"] and alone["learned"]


def test_never_more_workers_than_cases(monkeypatch) -> None:
    made = []

    class Spy(pool.ProcessPoolExecutor):
        def __init__(self, max_workers=None, **kw):
            made.append(max_workers)
            super().__init__(max_workers=max_workers, **kw)

    monkeypatch.setattr(pool, "ProcessPoolExecutor", Spy)
    cases = ex.figure2_cases(dts=(0.3,), continuous=False, **SMALL)
    ex.run_cases(cases, jobs=1000)
    assert made == [len(cases)]


# --- The report's numbers come from its table ---


def _synthetic_rows() -> dict[str, list[dict]]:
    """A table with distinctive numbers, failures included, under both readings."""
    rows2, rows1 = [], []
    base = {"gamma": 0.9, "tol": 0.01, "n_systems": 100, "max_steps": 10**9}
    base |= {"divergence_bound": None, "candidates_tried": 7, "seconds": 1.5}
    for m, q_scale in (("box", 7.31), ("linear", 5.93)):
        for seed in (0, 1, 2):
            for dt in (0.3, 0.03, 0.003, 3e-5, 3e-7, 0.0):
                au = 187 + seed + (0 if m == "box" else 11)
                rows2.append(
                    base
                    | {"figure": "2", "algorithm": "advantage_updating", "maximizer": m}
                    | {"dt": dt, "reward_noise_std": 0.0, "learning_rate": 0.6, "seed": seed}
                    | {"steps_to_learn": au, "learned": True, "failure": None, "n_diverged": 0}
                    | {"search": "grid", "trials": f"0.6={au}"}
                )
                if dt == 0.0:
                    continue
                fails = m == "box" and dt < 1e-4
                steps = None if fails else round(q_scale / dt * (1 + 0.013 * seed)) + 3
                trials = (
                    f"3=d100;1.7=d{37 + seed * 4};0.3=d{9 + seed};0.0001=-"
                    if fails
                    else f"3=d100;1.7={steps};0.3=-"
                )
                rows2.append(
                    base
                    | {"figure": "2", "algorithm": "q_learning", "maximizer": m, "dt": dt}
                    | {"reward_noise_std": 0.0, "seed": seed, "steps_to_learn": steps}
                    | {"learning_rate": None if fails else 1.7, "learned": not fails}
                    | {"failure": "max_steps" if fails else None, "n_diverged": 0}
                    | {"search": "grid", "trials": trials}
                )
            for noise in (0.0, 0.004, 0.021):
                for alg, steps in (("advantage_updating", 211), ("q_learning", 977 + 13 * seed)):
                    rows1.append(
                        base
                        | {"figure": "1", "algorithm": alg, "maximizer": m, "dt": 0.1}
                        | {"reward_noise_std": noise, "learning_rate": 0.4, "seed": seed}
                        | {"steps_to_learn": steps + int(noise * 1e4), "learned": True}
                        | {"failure": None, "n_diverged": 0, "search": "grid"}
                        | {"trials": f"0.4={steps + int(noise * 1e4)}"}
                    )
    return {"1": rows1, "2": rows2}


def _allowed_numbers(tables: dict[str, list[dict]]) -> set[float]:
    """Every number the report may print: cells, medians over seeds, their ratios, steps
    times dt, counts of rows, seeds and configurations."""
    allowed: set[float] = set()
    for rows in tables.values():
        for r in rows:
            allowed |= {float(v) for v in r.values() if isinstance(v, int | float)}
            for rate, steps, k in ex.parse_trials(r["trials"]):
                allowed |= {rate, float(k)} | ({float(steps)} if steps else set())
        for m in ("box", "linear"):
            x = "dt" if rows[0]["figure"] == "2" else "reward_noise_std"
            med = {
                alg: rp._steps([r for r in rows if r["maximizer"] == m], alg, x)
                for alg in ex.PAPER_ALGORITHMS
            }
            for by_x in med.values():
                for k, v in by_x.items():
                    if v is not None:
                        allowed |= {v, v * k}
            for k, a in med["advantage_updating"].items():
                b = med["q_learning"].get(k)
                if a is not None and b is not None:
                    allowed.add(b / a)
    allowed |= set(range(0, 400))  # counts: rows, seeds, configurations, systems
    return allowed


def _printed_numbers(text: str) -> list[tuple[float, float]]:
    """(value, half a unit of the last printed digit) for every number in ``text``."""
    out = []
    for tok in re.findall(r"(?<![\w.])\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?", text):
        t = tok.replace(",", "")
        mant = t.split("e")[0]
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        exp = int(t.split("e")[1]) if "e" in t else 0
        out.append((float(t), 0.5 * 10.0 ** (exp - decimals)))
    return out


def test_every_number_in_the_report_comes_from_its_table() -> None:
    tables = _synthetic_rows()
    text = rp.report(tables, "default", seconds=123.0, jobs=2)
    claims = [line for line in text.splitlines() if line.startswith("| ") and "paper" not in line]
    assert len(claims) >= 6
    allowed = sorted(_allowed_numbers(tables))
    for line in claims:
        measured = " ".join(line.split(" | ")[1:])  # the claim itself quotes the paper
        for value, half in _printed_numbers(measured):
            assert any(abs(value - a) <= half * 1.0001 for a in allowed), (value, line)
    # The failure is described by what the rows show, not by a formula: at dt = 3e-05
    # (after learning at 0.003) the rate 1.7 blew up 37, 41 and 45 of the 100 systems.
    assert "Q-learning learned at dt = 0.003 and not at dt = 3e-05: 3 of 3 seeds" in text
    assert "37 to 45 of the 100 systems' weights became non-finite" in text
    assert "of all 12 runs there, 9 ended with non-finite weights and 3 ran out" in text
    assert "1e-4 / 12" not in text and "Extrapolating" not in text
    # Both readings side by side, and each configuration where AU is slower named.
    assert "| box reading | linear reading |" in text
    assert "x at dt = 0.3 (" in text


def test_a_reduced_run_says_so_beside_each_claim() -> None:
    text = rp.report(_synthetic_rows(), "quick", seconds=3.0)
    assert "**This is a reduced run (--quick)" in text
    assert "| box reading, reduced run | linear reading, reduced run |" in text


# --- The results folder ---


@pytest.mark.serial
def test_the_output_folder_is_checked_before_computing(tmp_path) -> None:
    afile = tmp_path / "f.txt"
    afile.write_text("x")
    readonly = tmp_path / "ro"
    readonly.mkdir()
    readonly.chmod(0o500)
    cases = ["", str(afile), str(afile / "sub"), str(readonly)]
    if os.geteuid() == 0:  # root writes anywhere: only the other three can fail
        cases.remove(str(readonly))
    for out in cases:
        start = time.perf_counter()
        proc = _cli("reproduce", "--quick", "--out", out)
        assert proc.returncode == 2, (out, proc.stderr)
        assert "Traceback" not in proc.stderr and "--out" in proc.stderr, proc.stderr
        assert "usage: advantage-updating reproduce" in proc.stderr
        assert time.perf_counter() - start < 30  # refused before any computing


def test_a_run_replaces_the_results_together_and_removes_its_staging(tmp_path) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "mine.txt").write_text("a user's file")  # never touched
    (out / "figure1.csv").write_text("stale")
    rp.reproduce(("2",), "quick", out, jobs=1, maximizers="linear", progress=False)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["figure2.csv", "figure2.png", "mine.txt", "report.md"], names
    rows = ex.read_csv(out / "figure2.csv")
    assert {r["maximizer"] for r in rows} == {"linear"}


def _start_reproduce(out: Path) -> tuple[subprocess.Popen[str], list[int]]:
    """A default run into ``out`` (holding a previous run's files), once its workers compute."""
    out.mkdir()
    for name in rp.OUTPUTS:
        (out / name).write_text("previous run")
    proc = subprocess.Popen(
        [sys.executable, "-m", "advantage_updating", "reproduce", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    # Wait until the workers are computing (the first progress line or a few seconds).
    time.sleep(6)
    children = _children(proc.pid)
    assert children, "no worker processes were started"
    return proc, children


@pytest.mark.serial
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_or_kill_stops_reproduce_within_seconds_and_keeps_the_old_results(
    tmp_path, signum: int, code: int
) -> None:
    out = tmp_path / "results"
    proc, children = _start_reproduce(out)
    start = time.perf_counter()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert time.perf_counter() - start < 2.5, err
    assert proc.returncode == code and "Traceback" not in err, err
    time.sleep(0.2)
    assert not [c for c in children if _alive(c)], "worker processes left running"
    # The staging folder is gone too: only the previous run's files are there.
    assert sorted(p.name for p in out.iterdir()) == sorted(rp.OUTPUTS)
    assert all((out / n).read_text() == "previous run" for n in rp.OUTPUTS)


@pytest.mark.serial
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_workers_die_with_a_killed_run(tmp_path) -> None:
    """SIGKILL leaves no cleanup to the run itself: the workers must not compute on."""
    proc, children = _start_reproduce(tmp_path / "results")
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 5
    while [c for c in children if _alive(c)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c in children if _alive(c)], "worker processes left running"


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc/*/stat: field 4 is the parent)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in status


# --- The command line ---


def test_solve_checks_tiny_dt_and_survives_a_closed_pipe() -> None:
    proc = _cli("solve", "--dt", "1e-6")
    assert proc.returncode == 0 and ": OK" in proc.stdout, proc.stdout
    err = re.search(r"relative error ([\d.e+-]+)", proc.stdout)
    assert err and float(err.group(1)) < 1e-13
    shell = subprocess.run(
        f"{sys.executable} -m advantage_updating solve | head -3",
        shell=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert shell.returncode == 0 and len(shell.stdout.splitlines()) == 3
    assert "Traceback" not in shell.stderr and "BrokenPipe" not in shell.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["reproduce", "--jobs", "0"], "--jobs must be >= 1"),
        (["reproduce", "--dt-min", "-1"], "--dt-min"),
        (["reproduce", "--maximizer", "max"], "invalid choice"),
        (["solve", "--dt", "-1"], "dt"),
        (["solve", "--gamma", "2"], "gamma"),
    ],
)
def test_mistakes_print_one_line_with_their_commands_usage(args, message) -> None:
    proc = _cli(*args)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"usage: advantage-updating {args[0]}" in proc.stderr


def test_too_many_jobs_is_said_and_capped(tmp_path) -> None:
    proc = _cli(
        "reproduce", "--quick", "--figure", "2", "--jobs", "1000", "--out", str(tmp_path / "r")
    )
    assert proc.returncode == 0, proc.stderr
    assert "more than this machine's" in proc.stderr


def test_progress_is_one_plain_line_per_row_off_a_terminal(tmp_path) -> None:
    proc = _cli("reproduce", "--quick", "--figure", "2", "--out", str(tmp_path / "r"))
    assert proc.returncode == 0 and "\r" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("[figure 2 ")]
    rows = ex.read_csv(tmp_path / "r" / "figure2.csv")
    assert len(lines) == len(rows) and math.isfinite(len(rows))


def test_full_runs_its_smallest_dts_with_fewer_seeds_and_the_report_says_so() -> None:
    full = rp.PRESETS["full"]
    assert full.small_dt_seeds == 2 and full.box_dt_min == 1e-5
    items = rp._cases("2", full, list(full.seeds), ["box", "linear"], full.figure2_dts)
    cases = [c for i in items for c in ((i,) if isinstance(i, ex.Case) else i)]
    seeds = {
        (m, dt): {c.seed for c in cases if c.maximizer == m and c.dt == dt}
        for m in ("box", "linear")
        for dt in full.figure2_dts
    }
    assert seeds["linear", 1e-7] == {0, 1} and seeds["linear", 1e-5] == set(full.seeds)
    assert seeds["box", 1e-5] == set(full.seeds) and not seeds["box", 3e-6]
    # Every dt = 0 row (continuous time) keeps all the seeds.
    assert {c.seed for c in cases if c.dt == 0.0} == set(full.seeds)
    tables = _synthetic_rows()
    assert "Figure 2 has" not in rp.report(tables, "default", seconds=1.0)
    tables["2"] = [r for r in tables["2"] if r["dt"] >= 1e-4 or r["dt"] == 0 or r["seed"] < 2]
    text = rp.report(tables, "default", seconds=1.0)
    assert "Figure 2 has seeds [0, 1] at dt = 3e-05, 3e-07." in text


def test_presets_and_dt_min() -> None:
    full = rp.PRESETS["full"]
    assert full.figure2_dts[-1] == 1e-7 and len(full.seeds) == 5
    assert rp.figure2_dts(full, 3e-8) == (*full.figure2_dts, 3e-8)
    assert rp.figure2_dts(full, 2e-8)[-2:] == (3e-8, 2e-8)
    assert rp.figure2_dts(full, 1e-3) == full.figure2_dts  # no smaller than the preset's own
    assert rp.PRESETS["quick"].reduced and rp.PRESETS["default"].reduced is None
    with pytest.raises(ValueError, match="--dt-min"):
        rp.reproduce(preset="quick", dt_min=0.0, out="unused")
