"""hevems: an experiment pipeline for energy management of power-split hybrid electric vehicles."""

__version__ = "0.1.0"
