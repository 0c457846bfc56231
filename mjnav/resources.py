"""Locate the MJCF files shipped as package data (works from a wheel and editable installs)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def mjcf_path(name: str) -> Path:
    """Path of ``assets/mjcf/<name>`` inside the installed package."""
    path = Path(str(resources.files("mjnav.assets").joinpath("mjcf", name)))
    if not path.is_file():
        raise FileNotFoundError(f"mjnav asset {name!r} not found at {path}; is the package installed with its data?")
    return path
