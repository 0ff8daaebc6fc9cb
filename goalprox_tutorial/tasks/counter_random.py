"""Counter-based random numbers: draws that are a pure function of (seed, episode).

Every task draws the random parts of episode ``k`` of a copy seeded ``s`` from ``(s, k)`` alone,
for all copies in one array operation. So a batch of N copies seeded ``seed`` behaves exactly
like N single environments seeded ``seed, seed + 1, ...``, with no Python loop over copies, and
an evaluation episode is reproducible from its seed.
"""

from __future__ import annotations

import numpy as np


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 mixing function, elementwise on uint64 arrays (wrap-around is intended)."""
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def episode_random_bits(seeds: np.ndarray, episodes: np.ndarray, count: int) -> np.ndarray:
    """``count`` independent 53-bit integers per (seed, episode): uint64 (N, count).

    seeds, episodes: shape (N,) non-negative integers.
    """
    key = splitmix64(splitmix64(np.asarray(seeds, dtype=np.uint64)) ^ np.asarray(episodes, dtype=np.uint64))
    streams = splitmix64(np.arange(1, count + 1, dtype=np.uint64))  # (count,)
    return splitmix64(key[:, None] ^ streams[None, :]) >> np.uint64(11)


def episode_random_integers(seeds: np.ndarray, episodes: np.ndarray, bounds: tuple[int, ...]) -> np.ndarray:
    """Integers ``draws[i, j]`` uniform in ``[0, bounds[j])``, a pure function of (seed, episode).

    seeds, episodes: shape (N,) non-negative integers. Returns int64 of shape (N, len(bounds)).
    """
    bits = episode_random_bits(seeds, episodes, len(bounds))
    return (bits % np.asarray(bounds, dtype=np.uint64)).astype(np.int64)


def episode_random_uniforms(seeds: np.ndarray, episodes: np.ndarray, count: int, stream: int = 0) -> np.ndarray:
    """Floats uniform in [0, 1), (N, count), from the streams ``stream .. stream + count - 1`` of
    (seed, episode) -- disjoint from those of ``episode_random_integers`` when ``stream`` is
    at least the number of integer draws."""
    bits = episode_random_bits(seeds, episodes, stream + count)[:, stream:]
    return bits.astype(np.float64) / float(2**53)
