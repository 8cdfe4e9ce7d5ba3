import os
import sys
from pathlib import Path

from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))

# CI runs the property tests with a fixed seed sequence, so a landing is never decided by a rare
# example drawn that day; local runs explore new examples each time (bin/fuzz explores for longer).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
