"""graphmap: online object-level semantic mapping for legged robots."""

__version__ = "0.1.0"
