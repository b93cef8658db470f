"""hoijax: dynamic human-object interaction for a simulated SMPL-X humanoid, in JAX and MuJoCo MJX."""

import os as _os

# Headless rendering: MuJoCo picks its GL backend at import time; EGL works without a display.
_os.environ.setdefault("MUJOCO_GL", "egl")
