"""Moved to :mod:`sessile.reporting.report` (reporting lives above the analysis); this name
stays an alias of that module (the same module object, so its private names and
monkeypatches work as before)."""
import sys

from ..reporting import report as _moved

sys.modules[__name__] = _moved
