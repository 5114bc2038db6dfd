"""hevems: an experiment pipeline for energy management of power-split hybrid electric vehicles."""

from importlib.metadata import PackageNotFoundError, version

# the one place the version is written: pyproject.toml reads it (dynamic = ["version"])
__version__ = "0.1.0"


def installed_version() -> str:
    """The version of the installed distribution (importlib.metadata), else this source tree's."""
    try:
        return version("hevems")
    except PackageNotFoundError:  # a checkout on PYTHONPATH that was never installed
        return __version__
