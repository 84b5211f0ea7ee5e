"""Results tables: their columns, the search's trials as one cell, and CSV files written
and read back with every cell checked."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from advantage_updating.experiments.learners import (
    ALGORITHMS,
    MAXIMIZERS,
    METHODS,
    PAPER_ALGORITHMS,
)
from advantage_updating.experiments.systems import LQ_SYSTEMS

__all__ = ["COLUMNS", "LQ_COLUMNS", "format_trials", "parse_trials", "read_csv", "write_csv"]

#: The columns of every results table, in order.
COLUMNS = (
    "figure",
    "algorithm",
    "maximizer",
    "dt",
    "reward_noise_std",
    "learning_rate",
    "steps_to_learn",
    "learned",
    "seed",
    "failure",
    "n_diverged",
    "gamma",
    "tol",
    "n_systems",
    "max_steps",
    "divergence_bound",
    "search",
    "candidates_tried",
    "trials",
    "seconds",
)

#: The columns of a table of n-dimensional systems (:data:`LQ_SYSTEMS`): the system's name
#: first, then advantage updating's beta as a multiple of its rate, the form of the update
#: (``METHODS``), its weight ``phi`` ("auto" or a number; empty for the other methods) and
#: advantage learning's ``k`` (empty for the other algorithms) last.
LQ_COLUMNS = ("system", *COLUMNS, "beta_ratio", "method", "phi", "k")


def format_trials(trials: Sequence[tuple[float, int | None]], n_diverged: Sequence[int]) -> str:
    """A search's candidates as one table cell, "rate=outcome" joined by ";", in the order
    tried: the steps to learn, "dK" when K systems diverged (which ends a run), or "-" when
    the run used up its step budget (the best count so far, or max_steps)."""
    cells = []
    for (rate, steps), k in zip(trials, n_diverged, strict=True):
        outcome = str(steps) if steps is not None else (f"d{k}" if k else "-")
        cells.append(f"{rate:g}={outcome}")
    return ";".join(cells)


def parse_trials(cell: str | None) -> list[tuple[float, int | None, int]]:
    """:func:`format_trials`' cell back as (rate, steps to learn or None, systems diverged)."""
    out: list[tuple[float, int | None, int]] = []
    for item in (cell or "").split(";"):
        if not item:
            continue
        rate, outcome = item.split("=")
        if outcome.startswith("d"):
            out.append((float(rate), None, int(outcome[1:])))
        elif outcome == "-":
            out.append((float(rate), None, 0))
        else:
            out.append((float(rate), int(outcome), 0))
    return out


def write_csv(
    rows: Sequence[dict[str, Any]],
    path: str | os.PathLike[str],
    columns: Sequence[str] = COLUMNS,
) -> Path:
    """Writes a results table with ``columns`` (:data:`COLUMNS`, or :data:`LQ_COLUMNS` for
    n-dimensional systems); empty cells stand for None (not learned)."""
    if "system" not in columns:
        for row in rows:
            if row.get("algorithm") not in (None, *PAPER_ALGORITHMS):
                raise ValueError(
                    f"algorithm must be one of the paper's algorithms {PAPER_ALGORITHMS} in "
                    f"a 1-D table (the columns COLUMNS), got {row['algorithm']!r}: write "
                    "advantage learning's rows with the columns LQ_COLUMNS"
                )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    return path


_INT_COLUMNS = frozenset(
    {"steps_to_learn", "seed", "n_systems", "max_steps", "candidates_tried", "n_diverged"}
)
_FLOAT_COLUMNS = frozenset(
    {
        "dt",
        "reward_noise_std",
        "learning_rate",
        "gamma",
        "tol",
        "divergence_bound",
        "seconds",
        "beta_ratio",
        "phi",
        "k",
    }
)
#: The columns that are empty where a value does not apply (None).
_OPTIONAL_COLUMNS = frozenset(
    {
        "learning_rate",
        "steps_to_learn",
        "failure",
        "max_steps",
        "divergence_bound",
        "search",
        "trials",
        "phi",
        "k",
    }
)
_CHOICES: dict[str, tuple[str, ...]] = {
    "algorithm": ALGORITHMS,
    "maximizer": MAXIMIZERS,
    "learned": ("True", "False"),
    "failure": ("diverged", "max_steps"),
    "system": tuple(LQ_SYSTEMS),
    "method": METHODS,
}


def _cell(column: str, text: str, paper: bool = False) -> Any:
    """One cell of a results table as its value; ValueError says what is wrong with it.
    ``paper``: a table of the paper's 1-D system (:data:`COLUMNS`), whose figures run the
    paper's two algorithms only."""
    if paper and column == "algorithm" and text in ALGORITHMS and text not in PAPER_ALGORITHMS:
        raise ValueError(
            f"must be one of the paper's algorithms {PAPER_ALGORITHMS} in a 1-D table, got "
            f"{text!r} (advantage learning runs on the n-dimensional systems: a table with "
            "the columns LQ_COLUMNS)"
        )
    if text == "":
        if column in _OPTIONAL_COLUMNS:
            return None
        raise ValueError("is empty")
    if column in _CHOICES and text not in _CHOICES[column]:
        raise ValueError(f"must be one of {_CHOICES[column]}, got {text!r}")
    if column == "learned":
        return text == "True"
    if column in _INT_COLUMNS:
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"must be an integer, got {text!r}") from None
    if column == "phi" and text == "auto":
        return text
    if column == "trials":
        try:
            parse_trials(text)
        except ValueError:
            raise ValueError(f"must be rate=outcome items joined by ';', got {text!r}") from None
        return text
    if column in _FLOAT_COLUMNS:
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {text!r}")
        return v
    return text


def read_csv(
    path: str | os.PathLike[str], columns: Sequence[str] = COLUMNS
) -> list[dict[str, Any]]:
    """Reads a table written by :func:`write_csv`, with numbers and booleans restored.

    Every row is checked: the header must hold exactly ``columns`` (default
    :data:`COLUMNS`; :data:`LQ_COLUMNS` for an n-dimensional table), each
    row one field per column, each cell a value of its column's type (a ValueError names
    the file, the line and the column). A leading byte-order mark is allowed.
    """
    columns = tuple(columns)
    paper = "system" not in columns
    path = Path(path)
    rows = []
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected the header {columns}") from None
        except csv.Error as e:
            raise ValueError(f"{path}, line 1: {e}") from None
        if tuple(header) != columns:
            missing = [c for c in columns if c not in header]
            extra = [c for c in header if c not in columns]
            raise ValueError(
                f"{path}, line 1: the header must be the columns {columns} in order"
                + (f"; missing {missing}" if missing else "")
                + (f"; unknown {extra}" if extra else "")
            )
        try:
            for fields in reader:
                line = reader.line_num
                if len(fields) != len(columns):
                    raise ValueError(
                        f"{path}, line {line}: {len(fields)} fields, expected {len(columns)}"
                    )
                row: dict[str, Any] = {}
                for column, text in zip(columns, fields, strict=True):
                    try:
                        row[column] = _cell(column, text, paper)
                    except ValueError as e:
                        raise ValueError(f"{path}, line {line}, column {column!r}: {e}") from None
                rows.append(row)
        except csv.Error as e:
            raise ValueError(f"{path}, line {reader.line_num}: {e}") from None
    return rows
