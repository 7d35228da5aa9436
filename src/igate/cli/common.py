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
