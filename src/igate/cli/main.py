"""The ``igate`` console script.

Every user error (a :class:`igate.errors.UserError`) is printed as one line on
stderr and exits with status 2; no traceback.  Ctrl-C exits 130 after the command's
own cleanup (``igate fly`` lands first).
"""

from __future__ import annotations

import sys

import typer

from igate import __version__
from igate.cli.common import ConfigOpt, SetOpt, resolve
from igate.errors import UserError

app = typer.Typer(
    name="igate",
    help=(
        "IGate: identity-gated gesture control for the DJI Tello EDU.\n\n"
        "Only the enrolled operator's gestures fly the aircraft; a battery failsafe always wins. "
        "Every stage is logged per frame into a run directory."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

config_app = typer.Typer(help="Inspect the configuration.", no_args_is_help=True)
app.add_typer(config_app, name="config")


@config_app.command("show")
def config_show(config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """Print the resolved configuration (defaults <- FILE <- --set) as TOML."""
    from igate.config import to_toml

    typer.echo(to_toml(resolve(config, set_)), nl=False)


@config_app.command("keys")
def config_keys() -> None:
    """List every configuration key with its default, allowed values and meaning."""
    from igate.config import iter_specs

    for key, spec, default in iter_specs():
        typer.echo(f"{key} = {default!r}  # {spec.doc}; {spec.allowed()}")


@app.command("version")
def version() -> None:
    """Print the IGate version."""
    typer.echo(__version__)


def _register_optional_commands() -> None:
    """Commands whose modules carry heavy imports register lazily here."""
    from igate.cli import commands  # noqa: F401  (registers on import)


def main(argv: list[str] | None = None) -> int:
    _register_optional_commands()
    try:
        rc = app(args=argv, standalone_mode=False)
        if isinstance(rc, int):
            return rc
    except UserError as e:
        typer.echo(f"igate: error: {e}", err=True)
        return e.exit_code
    except KeyboardInterrupt:
        typer.echo("igate: interrupted", err=True)
        return 130
    except typer.Exit as e:  # pragma: no cover - typer raises this for --help in some paths
        return int(e.exit_code or 0)
    except Exception as e:  # usage errors from typer's (vendored) click
        if type(e).__name__ == "Abort":
            typer.echo("igate: aborted", err=True)
            return 130
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):
            # one line (click's usage block would make three): the message names the option
            ctx = getattr(e, "ctx", None)
            where = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            typer.echo(f"igate: error: {e.format_message()}{where}", err=True)
            return int(e.exit_code)
        raise
    return 0


def entry() -> None:  # pragma: no cover
    sys.exit(main())


