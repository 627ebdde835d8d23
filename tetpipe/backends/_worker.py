"""Child process of :mod:`tetpipe.backends._isolate`: ``python -m tetpipe.backends._worker FD_IN FD_OUT``."""

from __future__ import annotations

import sys

if __name__ == "__main__":
    from tetpipe.backends._isolate import _child

    _child(int(sys.argv[1]), int(sys.argv[2]))
