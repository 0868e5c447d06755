"""Defaults of `emorl view`, importable without loading viser or MuJoCo."""

DEFAULT_HOST = "127.0.0.1"
"""Localhost unless told: a replay can show unpublished results."""
DEFAULT_PORT = 8080
"""viser's usual port; the next free one is taken if it is busy."""
EXPORT_FPS = 10.0
"""Frames per simulated second in an exported HTML replay."""
EXPORT_MAX_FRAMES = 3000
"""Frames an export holds at most (fps is lowered beyond): keeps the file to a few MB."""
