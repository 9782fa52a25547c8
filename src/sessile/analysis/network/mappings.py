"""Contact-angle mappings: edge weights J_ij from contact angles (thesis §4.2, appendix A.2).

A mapping turns the contact angle c = |u_i·u_j| of each contact edge (dimensionless, in
[0, 1]) and a threshold contact angle c_t into a signed weight J (dimensionless). J > 0 is
a ferromagnetic (cohesive) link, J < 0 an antiferromagnetic one. Weights exist only on
contact edges (the H(delta_t - delta_ij) factor of eqs 4.3-4.5 is the network itself).

Definitions (MODEL-NOTES "Mappings", H(0) = 1 so c = c_t counts as cohesive):

=========  ==========================================  ==========
name       J(c; c_t)                                   thesis
=========  ==========================================  ==========
heaviside  H(c - c_t)                                  eq 4.3
signum     2 H(c - c_t) - 1                            eq 4.4
linear     c^n - c_t^n  (polynomial, n = 1 default)    eq 4.5
sigmoid    1 / (1 + exp(-a (c - c_t))) - 1/2           eq A.2
=========  ==========================================  ==========

The threshold c_t itself: :func:`check_ct` checks one value, :func:`parse_ct` reads the
``--ct`` text of the command line and of study files (a value, a comma list, sweeps
``start:stop:step``).

A user adds a fifth by subclassing :class:`Mapping` and calling :func:`register_mapping`::

    @register_mapping
    class CosineMapping(Mapping):
        name = "cosine"
        def weights(self, angle, ct):
            return np.cos(np.pi * (1 - angle)) - np.cos(np.pi * (1 - ct))
"""
from __future__ import annotations

import inspect
import math
from typing import ClassVar

import numpy as np

from ...errors import InputError

__all__ = [
    "Mapping", "HeavisideMapping", "SignumMapping", "LinearMapping", "SigmoidMapping",
    "MAPPINGS", "register_mapping", "get_mapping", "check_ct", "parse_ct", "MAX_CT_VALUES",
]

#: Most c_t values one ``--ct`` text may give (each costs a full set of community detections).
MAX_CT_VALUES = 1000


def check_ct(ct) -> float:
    """``ct`` as a float, or :class:`InputError` unless it is a number in [0, 1]."""
    try:
        value = float(ct)
    except (TypeError, ValueError):
        raise InputError(f"ct: expected a threshold contact angle in [0, 1], got {ct!r}") from None
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        raise InputError(f"ct: threshold contact angle must lie in [0, 1], got {ct!r}")
    return value


def _ct_number(text: str, what: str) -> float:
    # Imported on use, so that importing the mappings loads only numpy and sessile.errors.
    from ...checks import finite_number

    return finite_number(text, "--ct", what)


def _in_unit_interval(value: float, item: str) -> float:
    if not 0.0 <= value <= 1.0:
        raise InputError(f"--ct: threshold contact angle {value:g} (from {item!r}) is outside [0, 1]")
    return value


def parse_ct(text: str) -> list[float]:
    """c_t values (dimensionless, in [0, 1]) from ``--ct`` text: ``0.96``, ``0.8,0.9``,
    ``0.5:0.99:0.05`` or a mix.

    A sweep ``start:stop:step`` runs from start in steps of step up to stop, including stop
    when it lies on the grid (within 1e-9 steps). Every value must lie in [0, 1]; values are
    rounded to 10 decimals and repeats dropped, at most :data:`MAX_CT_VALUES` in all. Bad
    text raises :class:`InputError` starting ``--ct:`` and naming the entry.
    """
    values: list[float] = []
    items = [s.strip() for s in str(text).split(",")]
    if not any(items):
        raise InputError(f"--ct: expected a value, a comma list or start:stop:step, got {text!r}")
    for item in items:
        if not item:
            raise InputError(f"--ct: empty entry in {text!r}")
        parts = item.split(":")
        if len(parts) == 1:
            values.append(_in_unit_interval(_ct_number(item, "value"), item))
            continue
        if len(parts) != 3:
            raise InputError(f"--ct: a sweep is start:stop:step, got {item!r}")
        start, stop, step = (_ct_number(p, w) for p, w in zip(parts, ("start", "stop", "step")))
        if step <= 0:
            raise InputError(f"--ct: sweep step must be positive, got {step:g} in {item!r}")
        if stop < start:
            raise InputError(f"--ct: sweep stop {stop:g} is below its start {start:g} in {item!r}")
        _in_unit_interval(start, item)
        _in_unit_interval(stop, item)
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        if count + len(values) > MAX_CT_VALUES:
            raise InputError(f"--ct: the sweep {item!r} gives {count} values; at most {MAX_CT_VALUES} are allowed "
                             "(use a larger step)")
        values.extend(min(round(start + k * step, 10), stop) for k in range(count))
    return list(dict.fromkeys(round(v, 10) for v in values))


def _check_angle(angle) -> np.ndarray:
    a = np.asarray(angle, dtype=np.float64)
    if a.size and not (np.all(np.isfinite(a)) and a.min() >= 0.0 and a.max() <= 1.0):
        bad = a[~(np.isfinite(a) & (a >= 0) & (a <= 1))][0]
        raise InputError(f"angle: contact angles must lie in [0, 1], got {bad}")
    return a


class Mapping:
    """Base class: ``mapping(angle, ct) -> weights`` with ``angle`` (E,) in [0, 1].

    Subclasses set the class attribute ``name`` and implement :meth:`weights` on
    validated arrays; their constructor keyword arguments are the mapping's parameters.
    """

    name: ClassVar[str] = ""

    def weights(self, angle: np.ndarray, ct: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, angle, ct) -> np.ndarray:
        """(E,) float64 weights J for contact angles ``angle`` (E,) and threshold ``ct``."""
        return np.asarray(self.weights(_check_angle(angle), check_ct(ct)), dtype=np.float64)

    @property
    def params(self) -> dict:
        """The mapping's parameters by name (empty for parameter-free mappings)."""
        names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
        return {p: getattr(self, p) for p in names if hasattr(self, p)}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"


class HeavisideMapping(Mapping):
    """J = H(c - c_t), H(0) = 1 (eq 4.3). Weights are 0 or 1, so the optimum of Q is the
    connected components of the graph of edges with c >= c_t."""

    name = "heaviside"

    def weights(self, angle, ct):
        return (angle >= ct).astype(np.float64)


class SignumMapping(Mapping):
    """J = 2 H(c - c_t) - 1 (eq 4.4): +1 for c >= c_t, -1 otherwise."""

    name = "signum"

    def weights(self, angle, ct):
        return np.where(angle >= ct, 1.0, -1.0)


def _positive(field: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{field}: must be a positive finite number, got {value!r}")
    return v


class LinearMapping(Mapping):
    """J = c^n - c_t^n (eq 4.5), the polynomial mapping; ``exponent`` n > 0 (default 1)."""

    name = "linear"

    def __init__(self, exponent: float = 1.0):
        self.exponent = _positive("exponent", exponent)

    def weights(self, angle, ct):
        n = self.exponent
        return angle**n - ct**n


class SigmoidMapping(Mapping):
    """J = 1 / (1 + exp(-a (c - c_t))) - 1/2 (eq A.2); ``steepness`` a > 0 (default 50)."""

    name = "sigmoid"

    def __init__(self, steepness: float = 50.0):
        self.steepness = _positive("steepness", steepness)

    def weights(self, angle, ct):
        # 0.5 * tanh(z / 2) equals the logistic function minus 1/2 and cannot overflow.
        return 0.5 * np.tanh(0.5 * self.steepness * (angle - ct))


#: Registered mappings by name.
MAPPINGS: dict[str, type[Mapping]] = {}


def register_mapping(cls: type[Mapping]) -> type[Mapping]:
    """Add a :class:`Mapping` subclass to :data:`MAPPINGS` under its ``name`` (decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Mapping) and cls.name):
        raise TypeError("register_mapping expects a Mapping subclass with a non-empty name")
    MAPPINGS[cls.name] = cls
    return cls


for _cls in (HeavisideMapping, SignumMapping, LinearMapping, SigmoidMapping):
    register_mapping(_cls)


def get_mapping(name: str, **params) -> Mapping:
    """The mapping registered as ``name`` (case-insensitive), built with ``params``.

    Unknown names, and parameters the mapping does not take, raise :class:`InputError`
    naming the valid choices. ``get_mapping("linear", exponent=2)``.
    """
    if isinstance(name, Mapping):
        return name
    key = str(name).strip().lower()
    if key not in MAPPINGS:
        raise InputError(f"mapping: unknown mapping {name!r}; valid names: {', '.join(sorted(MAPPINGS))}")
    cls = MAPPINGS[key]
    accepted = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "args", "kwargs")]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        valid = ", ".join(accepted) if accepted else "none"
        raise InputError(f"mapping {key!r}: unknown parameter(s) {', '.join(unknown)}; valid parameters: {valid}")
    return cls(**params)
