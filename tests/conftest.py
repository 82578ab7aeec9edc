import os
import sys
from pathlib import Path

# the Pinocchio reference model is a test helper module beside the tests
sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("MPLBACKEND", "Agg")
