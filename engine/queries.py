"""Queries: what the water is like at arbitrary points, how high its surface is, how much
of it is in a region — SPH interpolation through the neighbour grid (to be written)."""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Sample:
    density: np.ndarray      # (M,) kg/m³
    velocity: np.ndarray     # (M, dim) m/s
    pressure: np.ndarray     # (M,) Pa
    wetness: np.ndarray      # (M,) 0 in air, 1 in the bulk


@dataclass(frozen=True)
class Amount:
    count: int
    volume: float            # m³ (m² in 2D), rest volume
    mass: float              # kg
    velocity: np.ndarray     # (dim,) m/s, mass-weighted mean


def sample(sim, points):
    raise NotImplementedError


def surface_height(sim, x):
    raise NotImplementedError


def amount_in(sim, region):
    raise NotImplementedError
