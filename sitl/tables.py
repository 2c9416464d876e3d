"""Tables for the review, the report and the command line, printed by tabulate.

* :func:`markdown` - a GitHub-flavoured Markdown table for the report: cells as given,
  unpadded (``| a | b |`` rows under a ``|---|---|`` rule), so a changed number changes
  one line of the report and nothing else;
* :func:`plain` - aligned columns for a terminal;
* :func:`metric_columns` - the terminal table of `sitl run`, `sitl compare` and
  `sitl review`: one row per metric, one column per run.

tabulate (the ``sitl`` extra) is imported on first use, so the command line's other
commands run without it.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, Iterable, Sequence


@functools.cache
def _markdown_format():
    """Pipes around cells padded by one space, '---' under each header, no alignment."""
    from tabulate import DataRow, TableFormat

    pipes = DataRow("|", "|", "|")
    return TableFormat(lineabove=None,
                       linebelowheader=lambda widths, aligns: "|" + "|".join("---" for _ in widths) + "|",
                       linebetweenrows=None, linebelow=None, headerrow=pipes, datarow=pipes,
                       padding=1, with_header_hide=None)


def markdown(headers: Iterable[str], rows: Iterable[Iterable[Any]]) -> str:
    """A Markdown table; a '|' inside a cell becomes '/'."""
    from tabulate import tabulate

    body = [[str(c).replace("|", "/") for c in r] for r in rows]
    return tabulate(body, headers=list(headers), tablefmt=_markdown_format(), disable_numparse=True,
                    stralign=None, numalign=None)


def plain(headers: Sequence[str], rows: Iterable[Sequence[Any]], first_left: bool = True) -> str:
    """Aligned columns, right-justified (the first left-justified with ``first_left``)."""
    from tabulate import tabulate

    body = [[str(c) for c in r] for r in rows]
    align = ["right"] * len(headers)
    if first_left and align:
        align[0] = "left"
    return tabulate(body, headers=list(headers), tablefmt="plain", disable_numparse=True,
                    colalign=align)


def metric_columns(labels: Sequence[str], keys: Iterable[str],
                   cell: Callable[[int, str], str]) -> str:
    """One row per metric key, one column per label; ``cell(column, key)`` gives the text."""
    rows = [[k] + [cell(i, k) for i in range(len(labels))] for k in keys]
    return plain(["", *labels], rows)


def fmt(v: Any, spec: str = "{}") -> str:
    """One value as table text: '-' for None, else ``spec.format(v)``, or ``str(v)`` where
    the spec does not suit the value (a string in a number's row)."""
    if v is None:
        return "-"
    try:
        return spec.format(v)
    except (ValueError, TypeError):
        return str(v)
