"""manip: highly redundant planar manipulators through clutter (Conkur & Buckingham)."""

__version__ = "0.1.0"
