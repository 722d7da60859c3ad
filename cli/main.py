"""Entry point: `wormti COMMAND ...`."""

from __future__ import annotations

import click

from wormti import __version__

from .optimize import optimize
from .plot import plot, reproduce
from .run import bench, run, statics
from .sweep import info, sweep, table


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wormti")
def cli() -> None:
    """wormti: friction-reduction vibration drilling, simulated in batches (Taichi engine).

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


def main() -> None:
    cli()


if __name__ == "__main__":
    main()
