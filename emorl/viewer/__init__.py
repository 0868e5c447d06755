"""The web viewer: replay run folders and sweeps in a browser (viser), live or exported.

Importing this package is cheap (no viser, no MuJoCo) so that `emorl run --view` can
call `launch_background` without loading the viewer into the run's process.
"""

from emorl.viewer.launch import launch_background

__all__ = ["launch_background"]
