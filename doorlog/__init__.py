"""doorlog: door-opening log analysis for the Toyota HSR."""

__version__ = "0.1.0"
