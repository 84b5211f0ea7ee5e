"""The command line against a user who makes every mistake: bad output folders, absurd
--jobs and --dt-min, tiny dt for solve, a missing optional dependency, Ctrl-C, SIGTERM and
SIGKILL while ``deep`` trains, and a stop while results are being written. Each mistake is
one line and exit status 2 before any computing; each stop leaves the old results complete
or the new ones, no staging or empty results folder, and no worker behind."""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_interrupt import default_sigint
from test_reproduce import _alive, _children

from advantage_updating import cli
from advantage_updating.experiments import _results, deep, lq
from advantage_updating.experiments import reproduce as rp

COMMANDS = ("reproduce", "lq", "deep")


class Computed(Exception):
    """Raised by the experiments' entry points: the command got past its checks."""


@pytest.fixture
def no_computing(monkeypatch: pytest.MonkeyPatch) -> None:
    """A command that gets as far as computing raises Computed instead of running."""

    def computed(*args: object, **kwargs: object) -> None:
        raise Computed

    monkeypatch.setattr(rp, "reproduce", computed)
    monkeypatch.setattr(lq, "run_preset", computed)
    monkeypatch.setattr(deep, "run_preset", computed)


def refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Runs the command in-process; it must exit with status 2 before computing, its
    stderr ending in one ``error:`` line naming the command. Returns that line."""
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "writing to" not in err, err
    assert not out, out
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"advantage-updating {argv[0]}: error: "), err
    return last


def _cli(*args: str, timeout: float = 60, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "advantage_updating", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,  # type: ignore[arg-type]
    )


# --- The output folder --------------------------------------------------------------------


def _bad_outs(tmp_path: Path) -> dict[str, tuple[str, str]]:
    """name -> (--out, what the message must say)."""
    afile = tmp_path / "f.txt"
    afile.write_text("keep")
    cases = {
        "a file": (str(afile), "is a file, not a folder"),
        "inside a file": (str(afile / "sub"), "is not a folder"),
        "empty": ("", "empty"),
        "under /proc": ("/proc/nope", "cannot be created"),
        # /proc exists and takes no new entry, even from root.
        "unwritable folder": ("/proc", "cannot be written"),
        "missing parent": (str(tmp_path / "no" / "such" / "x"), "does not exist"),
    }
    if os.geteuid() != 0:  # root writes into any mode-0500 folder
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        cases["read-only folder"] = (str(ro), "cannot be written")
    return cases


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="uses /proc")
@pytest.mark.usefixtures("no_computing")
@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_checks_its_output_folder_before_anything(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, (out, says) in _bad_outs(tmp_path).items():
        line = refused([command, "--quick", "--out", out], capsys)
        assert "--out" in line and says in line, (name, line)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["f.txt"] + (["ro"] if os.geteuid() != 0 else [])
    ), "a refused --out created something"
    assert (tmp_path / "f.txt").read_text() == "keep"


def test_a_bad_output_folder_is_one_line_from_the_real_command(tmp_path: Path) -> None:
    afile = tmp_path / "f"
    afile.write_text("keep")
    for command in COMMANDS:
        proc = _cli(command, "--quick", "--out", str(afile))
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.strip().splitlines()[-1] == (
            f"advantage-updating {command}: error: --out {str(afile)!r} is a file, not a folder"
        )
        assert not proc.stdout


def test_the_help_says_which_folders_are_created() -> None:
    for command in COMMANDS:
        text = " ".join(_cli(command, "--help").stdout.split())
        assert "only its last level: its parent folder must exist" in text, text


def test_a_run_creates_only_the_last_level_and_removes_it_if_it_wrote_nothing(
    tmp_path: Path,
) -> None:
    new = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt), _results.staged(new, ("a.csv",)) as staging:
        assert new.is_dir() and staging.parent == new
        (staging / "a.csv").write_text("half")
        raise KeyboardInterrupt
    assert not new.exists(), "an empty results folder was left behind"
    with _results.staged(new, ("a.csv",)) as staging:
        (staging / "a.csv").write_text("done")
    assert [p.name for p in new.iterdir()] == ["a.csv"]
    # An existing folder stays, emptied of nothing but the run's staging.
    with pytest.raises(KeyboardInterrupt), _results.staged(new, ("a.csv",)):
        raise KeyboardInterrupt
    assert (new / "a.csv").read_text() == "done" and len(list(new.iterdir())) == 1
    with pytest.raises(ValueError, match=r"its parent folder .* does not exist"):
        _results.prepare(tmp_path / "a" / "b")
    assert not (tmp_path / "a").exists()


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="POSIX signal masks")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_commit_waits_until_every_file_is_in_place(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signum: int
) -> None:
    out = tmp_path / "r"
    out.mkdir()
    names = ("a.csv", "b.png", "c.md")
    for name in names:
        (out / name).write_text("old")
    replace = os.replace

    def replace_then_signal(src: object, dst: object) -> None:
        replace(src, dst)  # type: ignore[arg-type]
        signal.raise_signal(signum)  # in the middle of the commit

    def stop(*_: object) -> None:
        raise KeyboardInterrupt

    # As the command line does: SIGTERM into a stop, SIGINT Python's own handler (a shell
    # without job control, or a pytest-xdist worker, may have started the tests with SIGINT
    # ignored).
    old_term = signal.signal(signal.SIGTERM, stop)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        monkeypatch.setattr(_results.os, "replace", replace_then_signal)
        with pytest.raises(KeyboardInterrupt), _results.staged(out, names) as staging:
            for name in names:
                (staging / name).write_text("new")
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    assert all((out / n).read_text() == "new" for n in names)


def test_a_sigterm_before_any_result_leaves_no_results_folder(tmp_path: Path) -> None:
    out = tmp_path / "fresh"
    proc = subprocess.Popen(
        [sys.executable, "-m", "advantage_updating", "lq", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    assert proc.stderr is not None
    assert proc.stderr.readline().startswith("lq: preset default; writing to")
    deadline = time.monotonic() + 20
    while not out.is_dir() and time.monotonic() < deadline:  # the run made it, to stage in
        time.sleep(0.01)
    assert out.is_dir()
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 143
    proc.stderr.close()
    assert not out.exists(), sorted(p.name for p in out.iterdir())


# --- --jobs and --dt-min ------------------------------------------------------------------


@pytest.mark.usefixtures("no_computing")
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("jobs", ["0", "-1", str(2**70), "1025"])
def test_jobs_outside_one_to_1024_is_refused(
    command: str, jobs: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = refused([command, "--quick", "--jobs", jobs, "--out", str(tmp_path / "r")], capsys)
    assert f"--jobs must be >= 1 and <= 1024 (worker processes), got {jobs}" in line
    assert not (tmp_path / "r").exists()


def test_jobs_is_refused_by_the_functions_too(tmp_path: Path) -> None:
    for bad in (0, -3, 2**70, True, 2.0):
        with pytest.raises(ValueError, match="--jobs must be >= 1 and <= 1024"):
            lq.run_preset("quick", tmp_path / "r", jobs=bad)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="--jobs must be >= 1 and <= 1024"):
            deep.sweep(deep.runs("quick"), jobs=bad)  # type: ignore[arg-type]
    assert not (tmp_path / "r").exists()


@pytest.mark.usefixtures("no_computing")
@pytest.mark.parametrize(
    ("command", "seed", "says"),
    [
        ("reproduce", "-1", "from 0 to 18446744073709551615, got -1"),
        ("reproduce", str(2**64), "from 0 to 18446744073709551615, got 18446744073709551616"),
        ("deep", "-1", "from 0 to 4294967295, got -1"),
        ("deep", str(2**32), "from 0 to 4294967295, got 4294967296"),
        # The default preset runs seeds --seed, --seed + 1, --seed + 2: all must fit.
        ("reproduce --default", str(2**64 - 2), "from 0 to 18446744073709551613 (the run uses 3"),
        # deep's default: 3 reported seeds, then the tuning grid's 2.
        ("deep --default", str(2**32 - 1), "from 0 to 4294967291 (the run uses 5 seeds"),
    ],
)
def test_a_seed_out_of_range_is_refused_before_computing(
    command: str, seed: str, says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    command, _, preset = command.partition(" --")
    size = [] if preset == "default" else ["--quick"]
    line = refused([command, *size, "--seed", seed, "--out", str(tmp_path / "r")], capsys)
    assert f"--seed must be {says}" in line, line


@pytest.mark.usefixtures("no_computing")
@pytest.mark.parametrize(
    ("dt_min", "says"),
    [
        ("0", "in (0, 1], got 0"),
        ("-1", "in (0, 1], got -1"),
        ("nan", "in (0, 1], got nan"),
        ("inf", "in (0, 1], got inf"),
        ("2", "in (0, 1], got 2"),
        ("1e-30", "below the supported 1e-08"),
        ("5e-9", "below the supported 1e-08"),
    ],
)
def test_dt_min_outside_the_supported_range_is_refused(
    dt_min: str, says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = refused(["reproduce", "--dt-min", dt_min, "--out", str(tmp_path / "r")], capsys)
    assert "--dt-min" in line and says in line, line
    if "supported" in says:
        assert "--force" in line
    assert not (tmp_path / "r").exists()


@pytest.mark.usefixtures("no_computing")
def test_dt_min_announces_its_cost_before_it_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The quick preset's Figure 2, per seed and reading: advantage updating at dt = 1 ...
    # 1e-4 and 0, 100,000 steps each; Q-learning at dt = 1 ... 1e-4, 100,000 + 20/dt steps
    # each (default_max_steps). dt = 3e-5 adds 100,000 + 766,666 steps to those 1,322,220.
    grows = (1_322_220 + 100_000 + 766_666) / 1_322_220
    with pytest.raises(Computed):
        cli.main(["reproduce", "--quick", "--dt-min", "3e-5", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert "adds 1 time step to Figure 2 (down to dt = 3e-05)" in err
    assert f"grows about {grows:.1f}-fold" in err, err
    # Below the supported range, --force runs it, said as loudly.
    with pytest.raises(Computed):
        cli.main(
            ["reproduce", "--quick", "--dt-min", "1e-30", "--force", "--out", str(tmp_path / "r")]
        )
    err = capsys.readouterr().err
    n = len(rp.figure2_dts(rp.PRESETS["quick"], 1e-30)) - 5
    assert f"adds {n} time steps to Figure 2 (down to dt = 1e-30)" in err, err
    assert not (tmp_path / "r").exists()


# --- solve at tiny dt ---------------------------------------------------------------------


@pytest.mark.parametrize("dt", ["1e-42", "1e-50", "1e-51", "1e-300", "5e-324"])
def test_solve_checks_every_tiny_dt(dt: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", "--dt", dt]) == 0
    out = capsys.readouterr().out
    check = re.search(r"relative error ([\d.e+-]+): (\w+)", out)
    assert check and check.group(2) == "OK", out
    assert float(check.group(1)) < 1e-13
    # As dt -> 0 the discrete solution tends to the continuous one: k1 = k2 -> 0.9487...
    k1 = float(re.search(r"k1 = ([\d.]+)", out).group(1))  # type: ignore[union-attr]
    assert math.isclose(k1, 0.948706385563598, rel_tol=1e-12)


# --- a missing optional dependency --------------------------------------------------------

_BLOCK = """
import sys

class Missing:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == {module!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None

sys.meta_path.insert(0, Missing())
from advantage_updating.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("module", ["torch", "stable_baselines3"])
def test_deep_without_the_sb3_extra_is_one_line_naming_it(module: str, tmp_path: Path) -> None:
    out = tmp_path / "r"
    proc = subprocess.run(
        [sys.executable, "-c", _BLOCK.format(module=module), "deep", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == (
        "advantage-updating deep: error: the deep experiment needs the sb3 extra "
        f"(stable-baselines3 and torch), and {module} cannot be imported: pip install "
        "'advantage-updating[sb3]'"
    ), proc.stderr
    assert not out.exists()


def test_the_extra_missing_where_the_runs_execute_is_named_too(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from concurrent.futures import ThreadPoolExecutor

    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` fails, as if missing
    with ThreadPoolExecutor(1) as pool, pytest.raises(ModuleNotFoundError, match=r"\[sb3\]"):
        deep.sweep(deep.runs("quick")[:1], executor=pool)


# --- deep: stops, kills and a stop while writing ------------------------------------------


def test_a_stop_while_deep_writes_keeps_the_old_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "deep"
    out.mkdir()
    for name in deep.OUTPUTS:
        (out / name).write_text("previous run")
    row = {k: None for k in deep.COLUMNS} | {"env": "lqr", "algorithm": "dau", "dt": 0.1}
    monkeypatch.setattr(deep, "sweep", lambda *a, **k: [row])

    def interrupted(rows: object, folder: Path) -> None:
        (Path(folder) / "deep_lqr.png").write_text("half drawn")
        raise KeyboardInterrupt  # Ctrl-C while the figures are drawn, deep.csv written

    monkeypatch.setattr(deep, "_plot_all", interrupted)
    with pytest.raises(KeyboardInterrupt):
        deep.run_preset("quick", out)
    assert sorted(p.name for p in out.iterdir()) == sorted(deep.OUTPUTS)
    assert all((out / n).read_text() == "previous run" for n in deep.OUTPUTS)


def _start_deep(out: Path, *options: str) -> tuple[subprocess.Popen[str], list[int]]:
    """``deep --quick`` into ``out``, once its workers are training (importing torch)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "advantage_updating",
            "deep",
            "--quick",
            *options,
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    assert proc.stderr is not None
    assert proc.stderr.readline().startswith("deep: preset quick, 6 runs; writing to")
    deadline = time.monotonic() + 20
    while not (children := _children(proc.pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert children, "no worker processes were started"
    time.sleep(2.0)  # well into their work: torch imported, models being built or trained
    assert proc.poll() is None
    return proc, children


def _gone(children: list[int], seconds: float) -> bool:
    """Whether the workers exit within ``seconds``; those that do not are killed (a failing
    test leaves no orphans behind either)."""
    deadline = time.monotonic() + seconds
    while [c for c in children if _alive(c)] and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [c for c in children if _alive(c)]
    for c in left:
        with contextlib.suppress(OSError):
            os.kill(c, signal.SIGKILL)
    return not left


@pytest.mark.parametrize(
    ("signum", "code", "options"),
    [
        (signal.SIGINT, 130, ()),
        (signal.SIGTERM, 143, ()),
        # One job is one worker too: the command itself never loads torch, whose teardown
        # at exit would take seconds.
        (signal.SIGINT, 130, ("--jobs", "1")),
    ],
)
def test_deep_stops_within_two_seconds_and_keeps_the_old_results(
    tmp_path: Path, signum: int, code: int, options: tuple[str, ...]
) -> None:
    out = tmp_path / "deep"
    out.mkdir()
    for name in deep.OUTPUTS:
        (out / name).write_text("previous run")
    proc, children = _start_deep(out, *options)
    start = time.monotonic()
    proc.send_signal(signum)
    try:
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            _gone(children, 0)
    seconds = time.monotonic() - start
    assert proc.stderr is not None
    err = proc.stderr.read()
    proc.stderr.close()
    assert seconds < 2.0, seconds
    assert proc.returncode == code and "Traceback" not in err, err
    assert _gone(children, 0.5), "worker processes left running"
    assert sorted(p.name for p in out.iterdir()) == sorted(deep.OUTPUTS)
    assert all((out / n).read_text() == "previous run" for n in deep.OUTPUTS)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_deep_workers_die_with_a_killed_run(tmp_path: Path) -> None:
    proc, children = _start_deep(tmp_path / "deep")
    proc.kill()
    proc.wait(timeout=10)
    assert proc.stderr is not None
    proc.stderr.close()
    assert _gone(children, 5.0), "worker processes left running"


def test_the_block_helper_blocks_what_it_should() -> None:
    """The meta-path finder of the missing-extra tests hides the module and nothing else."""
    code = textwrap.dedent(_BLOCK.format(module="torch")).replace(
        "from advantage_updating.cli import main\nsys.exit(main(sys.argv[1:]))\n",
        "import numpy\ntry:\n    import torch\nexcept ModuleNotFoundError as e:\n"
        "    print(e.name)\n",
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "torch", proc.stderr


# --- fuzz: any argument list ----------------------------------------------------------------

_VALUES = st.sampled_from(
    [
        "0",
        "1",
        "-1",
        "2",
        "1e-30",
        "5e-324",
        "1e-300",
        "1e308",
        "nan",
        "inf",
        "-inf",
        "0.03",
        "3e-8",
        "1e-8",
        "0.9",
        "1.0",
        str(2**70),
        str(-(2**70)),
        "",
        "x",
        "1e",
        "--",
        " 1",
    ]
)


@st.composite
def _argv(draw: st.DrawFn, tmp: Path) -> list[str]:
    command = draw(st.sampled_from(["reproduce", "lq", "deep", "solve"]))
    options = {
        "reproduce": ["--jobs", "--dt-min", "--seed", "--figure", "--maximizer", "--out"],
        "lq": ["--jobs", "--out"],
        "deep": ["--jobs", "--seed", "--out"],
        "solve": ["--dt", "--gamma"],
    }[command]
    flags = {"reproduce": ["--quick", "--full", "--force"], "lq": ["--quick"], "deep": ["--quick"]}
    argv = [command]
    for _ in range(draw(st.integers(0, 4))):
        if command in flags and draw(st.booleans()):
            argv.append(draw(st.sampled_from(flags[command])))
            continue
        option = draw(st.sampled_from(options))
        outs = ["", str(tmp / "f"), str(tmp / "new"), "/proc", "/proc/nope", str(tmp / "a/b")]
        value = draw(st.sampled_from(outs) if option == "--out" else _VALUES)
        argv += [option, value]
    if command != "solve" and "--out" not in argv:
        argv += ["--out", str(tmp / "new")]
    return argv


@pytest.mark.usefixtures("no_computing")
def test_any_argument_list_is_a_run_or_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "f").write_text("keep")

    # FUZZ_EXAMPLES raises the count, as in test_fuzz.py.
    @settings(
        max_examples=int(os.environ.get("FUZZ_EXAMPLES", "100")), deadline=5000, database=None
    )
    @given(_argv(tmp_path))
    def check(argv: list[str]) -> None:
        capsys.readouterr()
        try:
            code = cli.main(argv)
        except Computed:
            return
        except SystemExit as e:
            err = capsys.readouterr().err
            assert e.code == 2, (argv, err)
            assert "Traceback" not in err and err.strip().splitlines()[-1].startswith(
                f"advantage-updating {argv[0]}: error: "
            ), (argv, err)
            return
        out = capsys.readouterr().out
        assert argv[0] == "solve" and code == 0, (argv, out)
        assert ": OK" in out or "(dt = 0, " in out, (argv, out)  # dt = 0 has no steps to check

    check()
    # Nothing was created beside the file (the checks leave no probe, no folder).
    assert [p.name for p in tmp_path.iterdir()] == ["f"]
