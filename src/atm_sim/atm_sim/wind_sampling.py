"""Joint draws of the spatially correlated stochastic wind for fleets of any size.

The wind's components at every aircraft are ``N(0, sigma^2 C)`` with
``C_ij = exp(-beta d_ij)`` (thesis Eq. 3.30, :mod:`atm_common.wind`). Drawing that exactly
takes a Cholesky factorisation of the n x n matrix C, O(n^3) every wind sample period:
about 0.1 s of CPU at 1,000 aircraft on this project's machine (about 10 s at 5,000 by the
n^3 growth), against a sample period of 6 s. :class:`CorrelatedWindSampler` draws exactly
(the Cholesky factor, :func:`atm_common.wind.sample_correlated_wind`) up to
``exact_limit`` aircraft (500) and, above, with a nearest-neighbour conditional
approximation (Vecchia's, as used for large Gaussian fields in geostatistics): in a random
order, each aircraft's wind is drawn from
its exact conditional distribution given the winds already drawn at its parents -- the
(at most ``neighbours``, 8) nearest aircraft drawn before it that are correlated with it
by at least ``correlation_floor`` (0.01: within 46 km at beta 0.1 /km) --

    w_i = b_i . w_P(i) + sqrt(1 - b_i . c_i) z_i,    b_i = C_P(i)P(i)^-1 c_i,

with ``c_i`` the correlations of aircraft i with its parents P(i) and z_i standard normal.
A pair is exact when one is the other's parent and their other parents' draws are; pairs
not so linked keep what the chains of parents carry. The covariance this implies is
computed exactly in ``tests/test_sim_wind_sampling.py``: at the benchmark's density (200
aircraft in 600 km x 600 km) every correlation is within 0.011 of exp(-beta d) (what lies
below the floor), every aircraft's variance within 1e-3, and for pairs within 30 km the
relative error of 1 - h(d), which sets a close pair's relative wind (Eq. 3.30), stays
under 0.3 %. Five times denser traffic errs by up to about 4 % for close pairs (1 % at
the 99th percentile).

Cost per draw: a k-d tree pair search within the floor's distance, small solves for the
aircraft with more than one parent, and a sparse triangular solve; a few ms at 1,000
aircraft and 10-40 ms at 5,000 on this project's machine.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.linalg import spsolve_triangular
from scipy.spatial import cKDTree

from atm_common.wind import sample_correlated_wind

#: Aircraft up to which the wind is drawn exactly (dense Cholesky factor).
EXACT_LIMIT = 500
#: Most aircraft each aircraft's wind is conditioned on above EXACT_LIMIT (its nearest).
NEIGHBOURS = 8
#: Correlation below which an aircraft drawn before is not among the conditioning set:
#: aircraft farther apart than -ln(CORRELATION_FLOOR) / beta (46 km at beta 0.1 /km).
CORRELATION_FLOOR = 1e-2
#: Added to the diagonal of each conditioning set's correlation matrix (relative, tiny).
NUGGET = 1e-9
#: Conditioning-set sizes solved together (sets are padded up to the next of these).
_BATCHES = (2, 4)


class Conditioning(NamedTuple):
    """Who is conditioned on whom in one draw.

    Attributes:
        rank: (n,) the order in which the aircraft are drawn (every parent before its child).
        parents: (n, m) indices, nearest first; entries at or past ``sizes`` are 0 (unused).
        sizes: (n,) parents of each aircraft (0..m).
    """

    rank: np.ndarray
    parents: np.ndarray
    sizes: np.ndarray


class CorrelatedWindSampler:
    """Draws the stochastic wind at every aircraft: exact up to ``exact_limit``, above it the
    nearest-neighbour conditional approximation (module docstring).

    Args:
        exact_limit: largest fleet drawn exactly (>= 0).
        neighbours: most parents per aircraft, m (>= 1).
        correlation_floor: aircraft less correlated than this are not parents (in (0, 1)).
    """

    def __init__(
        self,
        exact_limit: int = EXACT_LIMIT,
        neighbours: int = NEIGHBOURS,
        correlation_floor: float = CORRELATION_FLOOR,
    ) -> None:
        if exact_limit < 0 or neighbours < 1 or not 0.0 < correlation_floor < 1.0:
            raise ValueError(
                "need exact_limit >= 0, neighbours >= 1 and a correlation floor in (0, 1)"
            )
        self.exact_limit = int(exact_limit)
        self.neighbours = int(neighbours)
        self.correlation_floor = float(correlation_floor)

    def sample(
        self, positions: np.ndarray, sigma: float, beta: float, rng: np.random.Generator
    ) -> np.ndarray:
        """One joint draw at ENU positions (n, 2) [m] -> (n, 2) [m/s]; see
        :func:`atm_common.wind.sample_correlated_wind` for sigma [m/s] and beta [1/m]."""
        points = np.atleast_2d(np.asarray(positions, dtype=float))[:, :2]
        n = len(points)
        if n <= self.exact_limit or sigma == 0.0 or beta <= 0.0:
            return sample_correlated_wind(points, sigma, beta, rng)
        conditioning = self.conditioning(points, beta, rng)
        weights, variance = conditional_weights(points, beta, conditioning)
        return sigma * draw(conditioning, weights, variance, rng.standard_normal((n, 2)))

    def conditioning(
        self, points: np.ndarray, beta: float, rng: np.random.Generator
    ) -> Conditioning:
        """The conditioning of one draw at (n, 2) positions [m], in a random order from
        ``rng``: each aircraft's parents are the (at most m) nearest aircraft drawn before it
        that are correlated by at least the floor."""
        n = len(points)
        m = self.neighbours
        rank = np.empty(n, dtype=np.intp)
        rank[rng.permutation(n)] = np.arange(n)
        radius = -math.log(self.correlation_floor) / beta
        pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
        first, second = pairs[:, 0], pairs[:, 1]
        later = rank[first] > rank[second]
        child = np.where(later, first, second)
        parent = np.where(later, second, first)
        east, north = points[:, 0], points[:, 1]
        de, dn = east[child] - east[parent], north[child] - north[parent]
        # by child, nearest parent first (squared distances stay below 2 radius^2)
        order = np.argsort(child * (2.0 * radius * radius + 1.0) + (de * de + dn * dn))
        child, parent = child[order], parent[order]
        per_child = np.bincount(child, minlength=n)
        starts = np.cumsum(per_child) - per_child
        slot = np.arange(len(child)) - starts[child]
        keep = slot < m
        parents = np.zeros((n, m), dtype=np.intp)
        parents[child[keep], slot[keep]] = parent[keep]
        count = np.minimum(per_child, m)
        return Conditioning(rank, parents, count)


def conditional_weights(
    points: np.ndarray, beta: float, conditioning: Conditioning
) -> tuple[np.ndarray, np.ndarray]:
    """Weights b_i (n, m) (0 past each aircraft's parents) and conditional variances (n,) of
    each aircraft's unit-variance wind given its parents' (exponential correlation, ``beta``
    [1/m])."""
    parents, count = conditioning.parents, conditioning.sizes
    n, m = parents.shape
    weights = np.zeros((n, m))
    variance = np.ones(n)
    single = np.flatnonzero(count == 1)  # one parent: the weight is the correlation
    if single.size:
        de = points[single, 0] - points[parents[single, 0], 0]
        dn = points[single, 1] - points[parents[single, 0], 1]
        correlation = np.exp(-beta * np.sqrt(de * de + dn * dn))
        weights[single, 0] = correlation
        variance[single] = np.maximum(1.0 - correlation * correlation, 0.0)
    low = 1
    for size in sorted({min(b, m) for b in _BATCHES if b > 1} | {m}):
        if size <= low:
            continue
        members = np.flatnonzero((count > low) & (count <= size))
        low = size
        if not members.size:
            continue
        sets = parents[members, :size]
        used = np.arange(size)[None, :] < count[members, None]
        east, north = points[sets, 0], points[sets, 1]
        de = east[:, :, None] - east[:, None, :]
        dn = north[:, :, None] - north[:, None, :]
        among = np.where(
            used[:, :, None] & used[:, None, :], np.exp(-beta * np.sqrt(de * de + dn * dn)), 0.0
        )
        # Unused slots get a unit diagonal; the nugget keeps a set invertible when parents
        # coincide (aircraft stacked at one horizontal position share one wind).
        diagonal = np.arange(size)
        among[:, diagonal, diagonal] = 1.0 + NUGGET
        de = east - points[members, 0:1]
        dn = north - points[members, 1:2]
        towards = np.where(used, np.exp(-beta * np.sqrt(de * de + dn * dn)), 0.0)
        solved = np.linalg.solve(among, towards[..., None])[..., 0]
        weights[members, :size] = solved
        variance[members] = np.maximum(1.0 - np.einsum("ij,ij->i", solved, towards), 0.0)
    return weights, variance


def draw(
    conditioning: Conditioning, weights: np.ndarray, variance: np.ndarray, normal: np.ndarray
) -> np.ndarray:
    """Unit-variance winds (n, 2) from standard normal draws (n, 2): w = (I - B)^-1 D^1/2 z,
    solved in the drawing order, where I - B is unit lower triangular (a triangular solve;
    nothing to factorise)."""
    rank, parents, count = conditioning
    n, m = parents.shape
    scaled = np.sqrt(variance)[:, None] * normal
    if n == 0:
        return scaled
    # Row k of I - B is the k-th aircraft drawn: -b at its parents' ranks, then 1 (CSR).
    drawn = np.argsort(rank)
    sizes = count[drawn]
    used = np.arange(m + 1)[None, :] < sizes[:, None] + 1
    columns = np.empty((n, m + 1), dtype=np.int32)
    columns[:, :m] = rank[parents[drawn]]
    values = np.empty((n, m + 1))
    values[:, :m] = -weights[drawn]
    # the diagonal goes in the slot after the last parent
    columns[np.arange(n), sizes] = np.arange(n, dtype=np.int32)
    values[np.arange(n), sizes] = 1.0
    pointers = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(sizes + 1, out=pointers[1:])
    matrix = csr_array((values[used], columns[used], pointers), shape=(n, n))
    wind = np.empty_like(scaled)
    wind[drawn] = spsolve_triangular(
        matrix, scaled[drawn], lower=True, unit_diagonal=True, overwrite_A=True, overwrite_b=True
    )
    return wind


def implied_covariance(
    conditioning: Conditioning, weights: np.ndarray, variance: np.ndarray
) -> np.ndarray:
    """The exact covariance (n, n) of the unit-variance winds that :func:`draw` makes (dense:
    for checking the approximation on small fleets). With B the weights as a matrix and D the
    variances, w = (I - B)^-1 D^1/2 z, so the covariance is (I - B)^-1 D (I - B)^-T."""
    parents, count = conditioning.parents, conditioning.sizes
    n, m = parents.shape
    used = np.arange(m)[None, :] < count[:, None]
    rows = np.repeat(np.arange(n), count)
    matrix = np.eye(n)
    np.subtract.at(matrix, (rows, parents[used]), weights[used])
    factor = np.linalg.solve(matrix, np.diag(np.sqrt(variance)))
    return factor @ factor.T
