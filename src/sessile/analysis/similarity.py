"""Moved to :mod:`sessile.analysis.detection.similarity`; this name stays an alias of that module
(the same module object, so its private names and monkeypatches work as before)."""
import sys

from .detection import similarity as _moved

sys.modules[__name__] = _moved
