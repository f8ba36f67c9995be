"""lrsim application: command line, configuration, the loop and its clocks, the timeline."""

__version__ = "0.1.0"
