"""sb3_toc's version (one place: ``setup.cfg`` reads it from here)."""

__version__ = "0.2.0"
