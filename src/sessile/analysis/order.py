"""Moved to :mod:`sessile.analysis.measures.order`; this name stays an alias of that module
(the same module object, so its private names and monkeypatches work as before)."""
import sys

from .measures import order as _moved

sys.modules[__name__] = _moved
