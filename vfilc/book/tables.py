"""How a chapter shows a table: whole, without pandas' row numbers, numbers formatted.

``display(df)`` in a chapter would print pandas' index (row numbers 9-21 of a filtered table,
which mean nothing to a reader), ``NaN`` for a missing value, every digit of a float
(``-118.956``) and, past 60 rows, a truncated table with "108 rows x 7 columns".
:func:`show_table` is what the chapters display instead: a meaningful index (a ``groupby``'s
keys, a named or labelled index) becomes ordinary columns and a plain row number is dropped;
a missing value reads "n/a"; a number is shown to ``digits`` significant digits; and a table
longer than ``fold`` rows is shown whole, folded under a line that says how many rows it has.

It only formats: the table a chapter computed is not changed.  :func:`shown_path` is how a
chapter names a file it wrote: relative to the repository (``data/results/ilc_toy.csv``) or
to the data folder, never as an absolute path of the machine that built the book.
"""

from __future__ import annotations

import html
import math
import numbers
from pathlib import Path

import pandas as pd

__all__ = ["MISSING", "fmt_value", "table_frame", "table_html", "show_table", "shown_path"]

#: how a missing value (NaN, None, NaT) reads in a shown table
MISSING = "n/a"


def fmt_value(value: object, digits: int = 4) -> str:
    """``value`` as a table shows it: "n/a" when missing, an integral number without
    decimals, any other number to ``digits`` significant digits (no exponent between 1e-4
    and 10**digits), anything else as ``str``."""
    if value is None or value is pd.NaT:
        return MISSING
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return MISSING
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if v == int(v) and abs(v) < 10**15:
            return str(int(v))
        if abs(v) >= 10**digits:
            return f"{v:.0f}"
        text = f"{v:.{digits}g}"
        return "0" if text in ("-0", "0") else text
    try:
        if pd.isna(value):
            return MISSING
    except (TypeError, ValueError):
        pass
    return str(value)


def _meaningful_index(index: pd.Index) -> bool:
    """Whether an index says something a reader needs (not a bare row number)."""
    if isinstance(index, pd.MultiIndex):
        return True
    if any(n is not None for n in index.names):
        return True
    return not pd.api.types.is_integer_dtype(index.dtype)


def table_frame(df: pd.DataFrame | pd.Series) -> pd.DataFrame:
    """``df`` with a meaningful index moved into columns and a row-number index dropped."""
    frame = df.to_frame() if isinstance(df, pd.Series) else df
    if _meaningful_index(frame.index):
        names = [n if n is not None else "" for n in frame.index.names]
        # an index level named as a column keeps both (reset_index would refuse)
        names = [f"{n} (index)" if n in frame.columns else n for n in names]
        frame = frame.copy()
        frame.index = frame.index.set_names(names)
        return frame.reset_index()
    return frame.reset_index(drop=True)


def _header(col: object) -> str:
    if isinstance(col, tuple):  # a MultiIndex column: its levels, joined
        return " ".join(str(c) for c in col if str(c))
    return str(col)


def table_html(df: pd.DataFrame | pd.Series, digits: int = 4, fold: int = 30) -> str:
    """The HTML of :func:`show_table` (a ``dataframe`` table, folded past ``fold`` rows)."""
    frame = table_frame(df)
    head = "".join(f"<th>{html.escape(_header(c))}</th>" for c in frame.columns)
    rows = []
    for values in frame.itertuples(index=False, name=None):
        cells = "".join(f"<td>{html.escape(fmt_value(v, digits))}</td>" for v in values)
        rows.append(f"<tr>{cells}</tr>")
    table = (
        '<div class="vfilc-table"><table class="dataframe">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div>"
    )
    if len(frame) > fold:
        table = (
            f"<details><summary>The whole table: {len(frame)} rows, {frame.shape[1]} columns "
            f"(click to open)</summary>{table}</details>"
        )
    return table


class _Table:
    """A shown table: HTML for the book and JupyterLab, Markdown-free plain text otherwise."""

    def __init__(self, df: pd.DataFrame | pd.Series, digits: int, fold: int) -> None:
        self._html = table_html(df, digits, fold)
        frame = table_frame(df)
        self._text = frame.map(lambda v: fmt_value(v, digits)).to_string(index=False)

    def _repr_html_(self) -> str:
        return self._html

    def __repr__(self) -> str:
        return self._text


def show_table(df: pd.DataFrame | pd.Series, digits: int = 4, fold: int = 30) -> _Table:
    """``df`` as a chapter shows it (see the module's text); the cell's last expression, or
    passed to ``display``."""
    return _Table(df, digits, fold)


def shown_path(path: str | Path) -> str:
    """``path`` as a chapter prints it: relative to the repository where it lies in it,
    ``$VFILC_DATA/...`` where it lies in a data folder elsewhere, else its file name."""
    from vfilc.core import config

    p = Path(path).resolve()
    root, data = config.ROOT.resolve(), Path(config.DATA_DIR).resolve()
    if p.is_relative_to(root):
        return p.relative_to(root).as_posix()
    if p.is_relative_to(data):
        return "$VFILC_DATA/" + p.relative_to(data).as_posix()
    return p.name
