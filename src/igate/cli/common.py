"""Options shared by the CLI commands: ``--config FILE`` and repeated ``--set``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from igate.config import Config, load_config

ConfigOpt = Annotated[
    Optional[Path],
    typer.Option("--config", "-c", help="TOML configuration file (defaults are the paper's values)."),
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option(
        "--set",
        "-s",
        help="Override one value, e.g. --set identity.k=4 (repeatable; TOML scalar syntax).",
    ),
]


def resolve(config: Optional[Path], overrides: Optional[list[str]]) -> Config:
    return load_config(config, overrides or ())


# -- option checks: one line naming the option and what was expected, before anything starts


def check_number(option: str, value: float | int | None, *, lo: float, hi: float = float("inf"),
                 lo_open: bool = False, what: str = "a number") -> None:
    """Refuse NaN, infinities and values outside [lo, hi] (or (lo, hi] with ``lo_open``)."""
    import math

    from igate.errors import UserError

    if value is None:
        return
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        rng = f"{'above' if lo_open else 'from'} {lo:g}" + ("" if math.isinf(hi) else f" to {hi:g}")
        raise UserError(f"{option} {value!r}: expected {what} {rng}")


def check_out_file(option: str, path: str | Path) -> None:
    """An output file: not an existing directory, and its parent a directory (or creatable)."""
    from igate.errors import UserError

    p = Path(path)
    if p.is_dir():
        raise UserError(f"{option} {str(p)!r}: is a directory; expected a file to write")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"{option} {str(p)!r}: {str(parent)!r} is not a directory; expected a writable path")


def check_out_dir(option: str, path: str | Path) -> None:
    """An output directory: not an existing file, and creatable."""
    from igate.errors import UserError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UserError(f"{option} {str(p)!r}: exists and is not a directory; expected a directory")
    if not p.exists():
        check_out_file(option, p)  # the nearest existing ancestor must be a directory


class writing:
    """``with writing("--out", path): ...`` turns an OSError while writing into one line naming the option."""

    def __init__(self, option: str, path: str | Path) -> None:
        self.option, self.path = option, str(path)

    def __enter__(self) -> "writing":
        return self

    def __exit__(self, et, e, tb) -> bool:
        from igate.errors import UserError

        if e is not None and isinstance(e, OSError):
            where = f" ({e.filename})" if getattr(e, "filename", None) and str(e.filename) != self.path else ""
            raise UserError(f"{self.option} {self.path!r}: cannot write{where}: {e.strerror or e}; "
                            "expected a writable path") from None
        return False
