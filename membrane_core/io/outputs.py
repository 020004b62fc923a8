"""Output paths and one-line messages shared by the command-line tools (cli.py, sweep.py)."""
from __future__ import annotations

import os
from pathlib import Path

from .case_schema import CaseError


def one_line(exc: BaseException) -> str:
    """The message of exc on one line (its type's name when it has no message)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def check_output_path(option: str, path: str, suffix: str | None = None) -> None:
    """CaseError naming the option when a file cannot be written at path: a wrong
    suffix, a missing folder, a folder in its place, or no write permission."""
    p = Path(path)
    if suffix and p.suffix.lower() != suffix:
        raise CaseError(f"{option} {path}: give a {suffix} file")
    if p.is_dir():
        raise CaseError(f"{option} {path}: is a folder; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise CaseError(f"{option} {path}: folder {parent} does not exist (create it first)")
    if (p.exists() and not os.access(p, os.W_OK)) or not os.access(parent, os.W_OK):
        raise CaseError(f"{option} {path}: not writable")
