"""TMT: photo-to-shape material transfer. This package holds the CLI and the synthetic world."""

__version__ = "0.1.0"
