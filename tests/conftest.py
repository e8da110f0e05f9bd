import sys
from pathlib import Path

# tests import the shared generators as `formulas`
sys.path.insert(0, str(Path(__file__).parent))
