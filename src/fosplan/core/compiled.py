"""Whether the compiled kernels can run: numba is installed.

Every module with a compiled kernel keeps a numpy path, used when numba is missing (and
the reference the kernels are tested against). They ask this one flag, found without
importing numba (its import takes about half a second, so the kernels import it on
first use).
"""

from __future__ import annotations

import importlib.util
from typing import Final

__all__ = ["NUMBA_AVAILABLE"]

#: numba is installed, so the compiled kernels can run.
NUMBA_AVAILABLE: Final = importlib.util.find_spec("numba") is not None
