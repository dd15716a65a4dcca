"""The springmesh command line. User errors print one line on stderr and exit with code 2.

One module per group of commands; the options that several commands share are defined once
in ``options``.
"""

import logging
import sys
import warnings

import numpy as np
import typer

from springmesh.errors import SpringmeshError

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="springmesh: deformable Mass-Spring-Damper materials on native physics engines.",
)


def _register() -> None:
    from springmesh.cli import calibration, env, grasp, run, sweep, topology, view

    for module in (topology, calibration, run, sweep, view, grasp, env):
        module.register(app)


_register()


class _Note(logging.Handler):
    """springmesh's notes (a first compilation, say) as one line on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        typer.echo(f"springmesh: note: {record.getMessage()}", err=True)


def _notes() -> None:
    log = logging.getLogger("springmesh")
    if not any(isinstance(h, _Note) for h in log.handlers):
        log.addHandler(_Note(logging.INFO))
        log.setLevel(logging.INFO)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning user errors into one line and exit code 2."""
    args = sys.argv[1:] if argv is None else list(argv)
    _notes()
    try:
        # numpy's floating-point warnings are not the user's concern: what goes wrong numerically
        # is caught and said by springmesh itself (guards, diagnostics), in one line.
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            rv = app(args=args or ["--help"], standalone_mode=False, prog_name="springmesh")
        return rv if isinstance(rv, int) else 0
    except SpringmeshError as e:
        typer.echo(f"springmesh: error: {e}", err=True)
        return 2
    except MemoryError as e:  # not one of springmesh's own: what numpy or an engine said
        what = " ".join(str(e).split()) or "an allocation failed"
        typer.echo(
            f"springmesh: error: out of memory ({what}); SPRINGMESH_MAX_NODES refuses large "
            "meshes before allocating: lower it on this machine, or make the mesh smaller",
            err=True,
        )
        return 2
    except typer.Exit as e:
        return e.exit_code
    except typer.Abort:
        typer.echo("springmesh: aborted", err=True)
        return 130
    except typer.TyperException as e:  # usage errors: unknown option, bad value, missing ...
        msg = " ".join(e.format_message().split())
        if getattr(e, "option_name", None) == "--profile":  # an engine's option since 2026-12
            msg = "no option --profile: an engine's profile is --engine-option profile=NAME"
        typer.echo(f"springmesh: error: {msg}", err=True)
        return 2


def entry() -> None:
    sys.exit(main())
