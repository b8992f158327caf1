"""Deterministic procedural noise (numpy): integer hashes, value noise and fractal sums.

Everything is a pure function of the coordinates and an integer ``seed``, so a texture can be
evaluated at any point set in any order and gives the same colours (the generator is
deterministic for a seed without sharing a random stream between textures).
"""

from __future__ import annotations

import numpy as np

_MASK32 = np.uint64(0xFFFFFFFF)


def hash_ints(*coords: np.ndarray, seed: int = 0) -> np.ndarray:
    """Uniform floats in [0, 1) ``[...]`` from integer lattice coordinates (broadcast) and a seed."""
    h = np.full(np.broadcast(*coords).shape, (seed * 0x9E3779B1 + 0x85EBCA6B) & 0xFFFFFFFF, dtype=np.uint64)
    primes = (0x27D4EB2F, 0x165667B1, 0x61C88647, 0x2545F491)
    for axis, c in enumerate(coords):
        c64 = np.asarray(c, dtype=np.int64).astype(np.uint64) & _MASK32
        h = (h ^ (c64 * np.uint64(primes[axis % 4]))) & _MASK32
        h = ((h ^ (h >> np.uint64(15))) * np.uint64(0x2C1B3C6D)) & _MASK32
        h = ((h ^ (h >> np.uint64(12))) * np.uint64(0x297A2D39)) & _MASK32
    h = h ^ (h >> np.uint64(15))
    return (h & _MASK32).astype(np.float64) / 4294967296.0


def value_noise(x: np.ndarray, y: np.ndarray, frequency: float, seed: int = 0) -> np.ndarray:
    """Smooth value noise in [0, 1) ``[...]`` at points ``x, y`` (metres), lattice step 1/frequency."""
    fx = np.asarray(x, dtype=np.float64) * frequency
    fy = np.asarray(y, dtype=np.float64) * frequency
    ix, iy = np.floor(fx), np.floor(fy)
    tx, ty = fx - ix, fy - iy
    tx = tx * tx * (3.0 - 2.0 * tx)  # smoothstep: no visible lattice creases
    ty = ty * ty * (3.0 - 2.0 * ty)
    ix, iy = ix.astype(np.int64), iy.astype(np.int64)
    v00 = hash_ints(ix, iy, seed=seed)
    v10 = hash_ints(ix + 1, iy, seed=seed)
    v01 = hash_ints(ix, iy + 1, seed=seed)
    v11 = hash_ints(ix + 1, iy + 1, seed=seed)
    return (v00 * (1 - tx) + v10 * tx) * (1 - ty) + (v01 * (1 - tx) + v11 * tx) * ty


def fbm(x: np.ndarray, y: np.ndarray, frequency: float, octaves: int = 4, seed: int = 0, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of value-noise octaves, centred: values in about [-0.5, 0.5] ``[...]``."""
    total = np.zeros(np.broadcast(np.asarray(x), np.asarray(y)).shape)
    amplitude, norm, f = 1.0, 0.0, frequency
    for octave in range(octaves):
        total += amplitude * (value_noise(x, y, f, seed=seed * 131 + octave) - 0.5)
        norm += amplitude
        amplitude *= gain
        f *= 2.03  # not exactly 2: octaves do not share lattice lines
    return total / norm


def cell_random(x: np.ndarray, y: np.ndarray, cell_w: float, cell_h: float, seed: int = 0) -> np.ndarray:
    """One uniform value in [0, 1) per rectangular cell (bricks, tiles, windows) ``[...]``."""
    return hash_ints(np.floor(np.asarray(x) / cell_w).astype(np.int64), np.floor(np.asarray(y) / cell_h).astype(np.int64), seed=seed)


def stripe(coord: np.ndarray, period: float, width: float, offset: float = 0.0) -> np.ndarray:
    """Boolean ``[...]``: ``coord`` lies in a stripe of ``width`` repeating every ``period``."""
    return np.mod(np.asarray(coord) - offset, period) < width
