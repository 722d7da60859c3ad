"""Shared option decorators, error handling and output helpers of the command line."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence

import click


class UsageProblem(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = 2

    def show(self, file=None) -> None:
        click.echo(f"error: {self.format_message()}", err=True)


def fail(message: str) -> None:
    raise UsageProblem(message)


_INTERRUPT = {"seen": False}


def _on_sigint(signum, frame) -> None:
    _INTERRUPT["seen"] = True
    raise KeyboardInterrupt


def check_interrupt() -> None:
    """Raise KeyboardInterrupt again if Ctrl-C came and was swallowed (Python drops an exception raised
    while a weakref callback or __del__ runs); progress callbacks call this, so a run still stops."""
    if _INTERRUPT["seen"]:
        raise KeyboardInterrupt


DEBUG_ENV = "WORMTI_DEBUG"
"""Set (WORMTI_DEBUG=1) to get the traceback of an input error instead of its one-line message."""

ARRANGEMENT_HELP = ("none (tools off), single (one shaker with its own generator), multi (one generator per "
                    "shaker, all in phase), earthworm (one generator at the bit-nearest shaker; the pulse travels "
                    "up the string and fades)")
ARRANGEMENTS_EPILOG = f"tools.arrangement: {ARRANGEMENT_HELP}. Tool positions are measured depths of the " \
    "shaker centres (tools.shaker_positions_m) or distances above the bit (tools.shaker_above_bit_m)."


class _AboveTheBar(logging.Handler):
    """The library's notices (logger "wormti", e.g. a cold compile's) as lines on stderr above any progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        echo_above(self.format(record))


def _notices_on_stderr() -> None:
    log = logging.getLogger("wormti")
    if not any(isinstance(h, _AboveTheBar) for h in log.handlers):
        log.addHandler(_AboveTheBar())
        log.setLevel(logging.INFO)


def handles_errors(fn):
    """Turn the library's errors (`wormti.WormtiError`) into one-line messages with exit code 2 (no traceback);
    anything else is a bug and stays a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from wormti.errors import WormtiError

        shown: set[str] = set()
        _notices_on_stderr()

        def show_warnings(caught) -> None:
            for w in caught:
                msg = str(w.message)
                # Python 3.12 raises SyntaxWarnings for escapes in Taichi's own sources at import
                if not issubclass(w.category, (DeprecationWarning, SyntaxWarning)) and msg not in shown:
                    shown.add(msg)
                    click.echo(f"warning: {msg}", err=True)

        def unraisable(info) -> None:
            # a Ctrl-C raised inside a weakref callback or __del__ is dropped by Python: it is remembered
            # (check_interrupt) rather than printed as a traceback
            if not issubclass(info.exc_type, KeyboardInterrupt):
                previous_hook(info)

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _INTERRUPT["seen"] = False
            main_thread = threading.current_thread() is threading.main_thread()
            previous = signal.signal(signal.SIGINT, _on_sigint) if main_thread else None
            previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable
            try:
                return fn(*args, **kwargs)
            except WormtiError as exc:
                if os.environ.get(DEBUG_ENV):  # where it was raised
                    raise
                raise UsageProblem(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
            except KeyboardInterrupt:
                show_warnings(caught)  # before the message, which is the last line
                # results files are written atomically, so none is left half-written; a sweep keeps its
                # finished batches and an optimisation its engine calls (rerunning the same command resumes)
                click.echo("interrupted: no partial results file was left; a sweep or an optimisation resumes "
                           "from its finished work when the same command is rerun", err=True)
                sys.exit(130)
            finally:
                sys.unraisablehook = previous_hook
                if main_thread:
                    signal.signal(signal.SIGINT, previous)
                show_warnings(caught)

    return wrapper


def case_options(fn):
    fn = click.option("--set", "sets", multiple=True, metavar="SECTION.KEY=VALUE",
                      help="Override a case key, e.g. --set friction.static=0.3 (repeatable).")(fn)
    return fn


def engine_options(fn):
    fn = click.option("--threads", type=click.IntRange(min=1), default=None,
                      help="CPU threads (default: all cores).")(fn)
    from wormti.engine.backend import ARCHS

    fn = click.option("--arch", type=click.Choice(ARCHS), default="cpu", show_default=True,
                      help="Taichi backend: cpu; cuda (NVIDIA GPU); vulkan (the GPU kernel through Vulkan, needs "
                           "float64 shaders). A GPU arch refuses (no silent fallback) when it is not present.")(fn)
    return fn


def units_option(fn):
    from wormti.units import SYSTEMS

    return click.option("--units", "unit_system", type=click.Choice(SYSTEMS), default="si", show_default=True,
                        help="Units of what is printed, tabled and plotted: si (m, kN, MPa, kg/m3) or field (ft, "
                             "klbf, psi, ppg, deg/100ft, ft/h). --json stays SI, the unit in each key.")(fn)


def json_option(fn):
    return click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout, nothing else.")(fn)


def emit_json(obj) -> None:
    """One JSON object on stdout; NaN (an empty window) becomes null so the output stays valid JSON."""
    click.echo(json.dumps(_clean(obj), default=_jsonable, allow_nan=False))


def _clean(x):
    import math

    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


@contextlib.contextmanager
def progress_bar(total: int, desc: str, enabled: bool = True, unit: str = "step") -> Iterator[Callable]:
    """A tqdm bar on stderr (done, rate, time left) for the `with` block; yields callback(done, total[, note]).

    The bar is drawn from the first update on (so an early error prints alone) and closed on any exit;
    `note` is shown after the rate. Print lines above it with `echo_above`.
    """
    from tqdm import tqdm

    state: dict = {}

    def update(done: float, total_now: int | None, note: str | None = None) -> None:
        check_interrupt()
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = tqdm(
                total=total_now or total or None, desc=desc, unit=unit, unit_scale=unit == "step",
                file=sys.stderr, disable=not enabled, leave=False, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.0f}/{total_fmt} {unit}s [{elapsed}<{remaining}, {rate_fmt}{postfix}]")
        if total_now and bar.total != total_now:  # the total may only be known once work starts
            bar.total = total_now
        if note:
            bar.set_postfix_str(note, refresh=False)
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        if "bar" in state:
            state["bar"].close()


def echo_above(message: str) -> None:
    """A line on stderr above any progress bar (which is redrawn below it)."""
    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)


# ----------------------------------------------------------------------------- printing a result
#
# Every command prints its result one way: `show(as_json, obj, lines)` gives --json the object (SI, the unit in
# each key) and otherwise the lines. A line is `(label, text)`, printed as `label` padded to the command's label
# width, a space and `text`; a plain string is printed as it is (a table's rows, a blank line). A table is a list of
# `Column`s over rows of values: `table_lines` scales each column's values into the display unit system and names
# that unit in the header ("bit depth (ft)"). The result objects of the library give the JSON object and the
# (label, text) lines (`to_json()`, `lines(unit_system)` or `summary(unit_system)`); the command only joins them:
#
#     r = library_call(...)
#     show(as_json, r.to_json, lambda: [*r.lines(unit_system), *table_lines(COLUMNS, r.rows(), unit_system),
#                                       *output_lines(store=output, figure=plot)])

LABEL_WIDTH = 11
"""The label column of a summary ("case        ...", "store       ...")."""


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a printed table.

    `get(row)` gives the cell's value (default: `row[key]`, a dict's key or a sequence's index); `unit` (an SI
    unit such as "m", "N") scales a number into the display units and names the unit in the header; `fmt` formats
    the value (format spec, e.g. ".1f"); the cell is aligned (`align`: ">" or "<") to `width`, after `gap` spaces.
    """

    head: str
    key: str | int | None = None
    fmt: str = ""
    width: int = 0
    align: str = ">"
    unit: str | None = None
    gap: int = 3
    get: Callable | None = None

    def header(self, unit_system: str) -> str:
        head = self.head
        if self.unit is not None:
            from wormti.units import display_unit

            head = f"{head} ({display_unit(self.unit, unit_system)[0]})"
        return " " * self.gap + f"{head:{self.align}{self.width}}"

    def cell(self, row, unit_system: str) -> str:
        value = self.get(row) if self.get is not None else row[self.key]
        if self.unit is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            from wormti.units import display_unit

            value = value * display_unit(self.unit, unit_system)[1]
        return " " * self.gap + f"{format(value, self.fmt):{self.align}{self.width}}"


def table_lines(columns: Sequence[Column], rows: Iterable, unit_system: str = "si", header: bool = True) -> list[str]:
    """The printed lines of a table: its header (unless `header` is false), then one line per row."""
    out = ["".join(c.header(unit_system) for c in columns)] if header else []
    return out + ["".join(c.cell(row, unit_system) for c in columns) for row in rows]


def echo_lines(lines: Iterable, width: int = LABEL_WIDTH) -> None:
    """Print summary lines: `(label, text)` as the label padded to `width`, a space and the text; a string as is."""
    for line in lines:
        click.echo(line if isinstance(line, str) else f"{line[0]:<{width}} {line[1]}")


def output_lines(**paths) -> list[tuple[str, str]]:
    """The (label, path) lines of the files a command wrote, in the order given, e.g. `output_lines(store=out,
    figure=fig)`; a None path is left out."""
    return [(label, str(path)) for label, path in paths.items() if path is not None]


def show(as_json: bool, obj, lines: Iterable | Callable[[], Iterable] = (), width: int = LABEL_WIDTH) -> None:
    """A command's result: `obj` (or what `obj()` gives) as one JSON object with --json, else its `lines` (or what
    `lines()` gives) through `echo_lines`; as callables, only the one printed is formed."""
    if as_json:
        emit_json(obj() if callable(obj) else obj)
    else:
        echo_lines(lines() if callable(lines) else lines, width)
