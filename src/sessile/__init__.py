"""sessile: simulate and analyse growing colonies of rod-shaped bacteria."""
from __future__ import annotations

__version__ = "0.1.0"

from .colony import Colony  # noqa: E402
from .config import Config, load_config  # noqa: E402
from .errors import BlowUpError, InputError, SessileError  # noqa: E402

__all__ = ["Colony", "Config", "load_config", "SessileError", "InputError", "BlowUpError", "__version__"]
