"""activemount._version: the one place the package version is written, as pyproject.toml and
the installed distribution say."""

import importlib.metadata
import tomllib
from pathlib import Path

import activemount
from activemount._version import __version__

ROOT = Path(__file__).resolve().parents[1]


def test_the_version_is_pyprojects_and_the_installed_distributions():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert __version__ == project["version"]
    assert importlib.metadata.version("activemount") == __version__
    assert activemount.__version__ is __version__


def test_the_version_is_a_release_number():
    parts = __version__.split(".")
    assert len(parts) == 3 and all(p.isdigit() for p in parts), __version__
