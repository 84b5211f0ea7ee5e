"""The results folder of the experiment commands (``reproduce``, ``lq``, ``deep``): checked
before any computing, written through a staging folder inside it, and replaced as a whole.

``out`` then holds the previous complete results or the new ones, never a mix, whatever
stops the run (an error, Ctrl-C, SIGTERM); and a run that created ``out`` and stopped before
writing anything removes it again.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path

#: What ``--out`` accepts, for the commands' ``--help``.
OUT_HELP = (
    "output folder; created if missing, but only its last level: its parent folder must "
    "exist. Checked for writing before any computing; the run's files there are replaced "
    "together once all are written"
)


def check_output(out: str | os.PathLike[str]) -> Path:
    """``out`` as a Path, once it is sure that results can be written there: an existing
    folder that takes a new file, or a missing one whose parent exists and takes it. Leaves
    nothing behind; ValueError (naming ``--out``) says what is wrong."""
    text = os.fspath(out)
    if not isinstance(text, str):
        text = os.fsdecode(text)
    if text == "":
        raise ValueError("--out must name a folder, got an empty string")
    path = Path(text)
    try:
        if path.exists():
            if not path.is_dir():
                raise ValueError(f"--out {text!r} is a file, not a folder")
            try:
                os.rmdir(tempfile.mkdtemp(prefix=".probe-", dir=path))
            except OSError as e:
                raise ValueError(
                    f"--out {text!r} cannot be written (a test folder there could not be "
                    f"created: {e.strerror or e})"
                ) from None
            return path
        parent = path.parent
        if not parent.is_dir():
            what = "is not a folder" if parent.exists() else "does not exist"
            raise ValueError(
                f"--out {text!r}: its parent folder {str(parent)!r} {what} (only the last "
                "level of --out is created)"
            )
        path.mkdir()
        path.rmdir()
    except OSError as e:
        raise ValueError(f"--out {text!r} cannot be created: {e.strerror or e}") from None
    except ValueError as e:
        if str(e).startswith("--out"):
            raise
        raise ValueError(f"--out {text!r} is not a usable path: {e}") from None
    return path


def prepare(out: str | os.PathLike[str], prefix: str = "run") -> tuple[Path, bool]:
    """Checks ``out`` (``check_output``), creates it if missing (the last level only) and
    returns (a fresh staging folder inside it, whether ``out`` was created)."""
    path = check_output(out)
    created = False
    try:
        if not path.is_dir():
            path.mkdir()
            created = True
        staging = Path(tempfile.mkdtemp(prefix=f".{prefix}-", dir=path))
    except OSError as e:
        if created:
            with suppress(OSError):
                path.rmdir()
        raise ValueError(f"--out {str(out)!r} cannot be written: {e.strerror or e}") from None
    return staging, created


@contextmanager
def staged(
    out: str | os.PathLike[str], outputs: Sequence[str], prefix: str = "run"
) -> Iterator[Path]:
    """A staging folder for one run's ``outputs``: what the block writes there replaces
    those files in ``out`` when the block ends normally (``commit``); in every case the
    staging folder goes, and ``out`` too if this run created it and it is still empty."""
    path = Path(os.fspath(out))
    created = False
    staging: Path | None = None
    try:
        staging, created = prepare(out, prefix)
        yield staging
        commit(staging, path, outputs)
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        if created:
            with suppress(OSError):  # not empty: the results are there
                path.rmdir()


#: The signals that stop a run (Ctrl-C, `kill`): held back while the results are replaced.
_STOP = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def no_interrupt() -> Iterator[None]:
    """Holds Ctrl-C (SIGINT) and SIGTERM back while the block runs, delivering them
    afterwards."""
    block = hasattr(signal, "pthread_sigmask")
    if block:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)
    try:
        yield
    finally:
        if block:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def commit(staging: Path, out: Path, outputs: Sequence[str]) -> None:
    """Moves every file of ``staging`` into ``out`` and removes the run's other ``outputs``
    left from an earlier run, as one step that Ctrl-C or SIGTERM cannot cut."""
    written = {p.name for p in staging.iterdir()}
    with no_interrupt():
        for name in outputs:
            if name in written:
                os.replace(staging / name, out / name)
            else:
                (out / name).unlink(missing_ok=True)
    shutil.rmtree(staging, ignore_errors=True)
