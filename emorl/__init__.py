"""emorl: a MuJoCo testbed for the role of emotions in autonomous robot learning."""

import os

# Headless by default: dm_control picks an OpenGL backend at import time, and
# nothing in emorl renders through it. Users who render set MUJOCO_GL themselves.
os.environ.setdefault("MUJOCO_GL", "disable")

__version__ = "0.1.0"
