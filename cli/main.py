"""Entry point: `wormti COMMAND ...`."""

from __future__ import annotations

import sys

import click

from wormti import __version__

from .common import ARRANGEMENTS_EPILOG
from .optimize import optimize
from .plot import plot
from .reach import reach
from .reproduce import reproduce
from .run import bench, run, statics
from .sweep import info, sweep, table
from .td import td
from .verify import verify


@click.group(context_settings={"help_option_names": ["-h", "--help"]}, epilog=ARRANGEMENTS_EPILOG)
@click.version_option(__version__, prog_name="wormti")
def cli() -> None:
    """wormti: friction reduction in sliding drilling (vibration tools, top-drive rocking), simulated in batches
    (Taichi engine).

    Start with `wormti run` (the built-in default case), then `wormti run CASE.toml`.
    """


cli.add_command(run)
cli.add_command(statics)
cli.add_command(bench)
cli.add_command(sweep)
cli.add_command(info)
cli.add_command(table)
cli.add_command(optimize)
cli.add_command(plot)
cli.add_command(reproduce)
cli.add_command(verify)
cli.add_command(td)
cli.add_command(reach)


def main() -> None:
    """The console script: click's usage errors as one line too (`error: ...`, exit code 2)."""
    try:
        rv = cli.main(standalone_mode=False)
    except click.UsageError as exc:
        where = f" (see `{exc.ctx.command_path} --help`)" if exc.ctx is not None else ""
        click.echo(f"error: {exc.format_message()}{where}", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.Abort:
        click.echo("interrupted", err=True)
        sys.exit(130)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
