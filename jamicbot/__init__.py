"""jamicbot: control stack of a free-flying space-robot experiment in a drop shaft."""

__version__ = "0.1.0"
