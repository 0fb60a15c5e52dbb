"""Argument checks for the public API: each raises a ValueError (TypeError for a wrong type)
that names the argument and what was wrong, before anything is changed."""
import math

import numpy as np


def number(name, value, *, positive=False, non_negative=False, maximum=None):
    """A finite real number (bools refused), optionally > 0, ≥ 0 or ≤ maximum."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    if non_negative and value < 0:
        raise ValueError(f"{name} must be ≥ 0, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be ≤ {maximum}, got {value}")
    return value


def integer(name, value, *, minimum=None):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be ≥ {minimum}, got {value}")
    return int(value)


def vector(name, value, dim):
    """A finite vector of length dim, as a float64 array."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of {dim} numbers, got {value!r}") from None
    if arr.shape != (dim,):
        raise ValueError(f"{name} must have {dim} components (dim={dim}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr.copy()


def rows(name, value, dim, count=None):
    """An (N, dim) finite float64 array (C-contiguous copy); N must equal count if given."""
    try:
        arr = np.array(value, dtype=np.float64, order="C")
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an (N, {dim}) array of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}), got {arr.shape}")
    if count is not None and arr.shape[0] != count:
        raise ValueError(f"{name} must have {count} rows, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise ValueError(f"{name} has a NaN or infinite value (row {bad})")
    return arr


def float_type(name, value):
    """np.float32 or np.float64 (as a dtype) from a dtype, a type or its name."""
    try:
        dt = None if value is None else np.dtype(value)
    except TypeError:
        dt = None
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)) or isinstance(value, bool):
        raise ValueError(f"{name} must be float32 or float64, got {value!r}")
    return dt


def choice(name, value, options):
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"unknown {name} {value!r}; known: {sorted(options)}")
    return value


def known_options(owner, options, known):
    """Refuse option names ``owner`` does not take, naming them and the ones it does."""
    unknown = set(options) - set(known)
    if unknown:
        raise ValueError(f"unknown {owner} option(s) {sorted(unknown)}; known: {list(known)}")


def boolean(name, value):
    """``value`` as a bool; anything but True or False (numpy's included) raises, naming ``name``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r}")
