"""Virtual bearing test bench: engine, scenario model and command line."""

__version__ = "0.1.0"
