"""Moved to :mod:`sessile.analysis.network.contacts`; this name stays an alias of that module
(the same module object, so its private names and monkeypatches work as before)."""
import sys

from .network import contacts as _moved

sys.modules[__name__] = _moved
