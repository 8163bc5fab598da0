"""Write ``baseline.npz``: what the embedded model and Table V give today.

Run from the repository root, only when a change of behaviour is intended (a refitted
model, a physics change of the virtual cell), and say so in the commit::

    .venv/bin/python tests/regression/make_baseline.py

``test_behaviour_regression.py`` then checks every later restructuring against it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from cases import behaviour


def main() -> None:
    out = behaviour()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True,
                            text=True, check=False).stdout.strip()
    arrays = {k: np.asarray(v) for k, v in out.items()}
    arrays["_meta"] = np.array(json.dumps({"commit": commit}))
    np.savez_compressed(Path(__file__).with_name("baseline.npz"), **arrays)


if __name__ == "__main__":
    main()
