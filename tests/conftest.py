import os
import sys
from pathlib import Path

# tests import the shared generators as `formulas`
sys.path.insert(0, str(Path(__file__).parent))

# MuJoCo picks its GL backend when first imported: a test that imports it before the
# Panda environment does must not leave the later render tests without one
os.environ.setdefault("MUJOCO_GL", "egl")
