"""Free vibration of a uniform Euler-Bernoulli beam on end springs (model.md §4).

The beam (length ``L``, mass ``m``, bending stiffness ``E I``) rests on a spring
``k1`` at the front end (x = 0) and ``k2`` at the rear end (x = L). A mode
``W(x)`` with ``k^4 = rho A w^2 / (E I)`` satisfies::

    W''(0) = 0,  W''(L) = 0,  E I W'''(0) = -k1 W(0),  E I W'''(L) = k2 W(L)

Everything is computed in the dimensionless coordinate ``xi = x / L`` with the
eigenvalue ``lam = k L`` and the spring numbers ``beta = k L^3 / (E I)``.

Numerics
--------
* Basis ``W = a1 cos(lam xi) + a2 sin(lam xi) + a3 exp(-lam xi) + a4 exp(-lam (1 - xi))``:
  every term is bounded by 1 on [0, 1], so unlike cosh/sinh the determinant
  does not cancel catastrophically for high modes. Each row of the 4x4
  boundary matrix is divided by its largest entry (a positive, continuous
  factor: the sign changes of the determinant are kept and it stays O(1)).
* With equal springs (k1 == k2) the problem splits exactly into symmetric and
  antisymmetric modes, solved on the half beam. This removes the exact double
  roots that occur where a symmetric and an antisymmetric branch cross.
* Roots are bracketed by a scan in ``lam`` (relative step 1 % below lam = 5,
  0.05 above: the two rigid-like roots are at least a factor 3^(1/4) apart, the
  bending roots ~pi apart), cross-checked against a coarse Hermite FEM (whose
  frequencies are upper bounds); missing roots trigger a local dense re-scan.
  Every bracket is refined at once (vectorized Illinois regula falsi) to machine precision.

Mode normalization: ``rho A int_0^L W^2 dx = m`` (i.e. the mean of ``W^2`` over
the beam is 1, ``W`` dimensionless) with the sign chosen so that ``W(0) > 0``
(or ``W'(0) > 0`` when ``W(0)`` is ~0). The chordless shape is
``V(x) = W(x) - W(0) - (W(L) - W(0)) x / L`` (model.md §2), ``V(0) = V(L) = 0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg

from .beam import (
    MAX_MODES,
    ChordlessBasis,
    augmenting_transform,
    beam_key,
    beam_matrices,
    check_count,
    chord_split_pencil,
    gauss_legendre,
)
from .params import Suspension, Vehicle

__all__ = [
    "BeamMode",
    "ChordlessBasis",
    "characteristic_determinant",
    "beam_frequencies",
    "mode_shapes",
    "chordless_basis",
    "gauss_legendre",
    "MAX_MODES",
]

# ---------------------------------------------------------------------------
# basis functions and the boundary matrix


def _basis(lam: float, a: float, xi: np.ndarray, deriv: int) -> np.ndarray:
    """d^deriv/dxi^deriv of [cos lam xi, sin lam xi, e^{-lam xi}, e^{-lam (a - xi)}].

    Returns shape (len(xi), 4). ``a`` is the segment length (1 for the whole
    beam, 1/2 for the symmetric/antisymmetric half problems).
    """
    xi = np.asarray(xi, dtype=float)
    c, s = np.cos(lam * xi), np.sin(lam * xi)
    e0, e1 = np.exp(-lam * xi), np.exp(-lam * (a - xi))
    # cos/sin cycle with period 4, the exponentials alternate sign / keep it
    trig = [(c, s), (-s, c), (-c, -s), (s, -c)][deriv % 4]
    sign0 = -1.0 if deriv % 2 else 1.0
    return lam**deriv * np.stack([trig[0], trig[1], sign0 * e0, e1], axis=-1)


def _boundary_matrices(lams, beta1: float, beta2: float, end: str) -> np.ndarray:
    """Row-scaled 4x4 boundary matrices ``D(lam)``, shape (len(lams), 4, 4); ``det D = 0`` at
    the eigenvalues.

    end = "spring": whole beam, spring ``beta2`` at xi = 1.
    end = "sym" / "anti": half beam [0, 1/2], symmetric (W' = W''' = 0) or
    antisymmetric (W = W'' = 0) conditions at mid-span.

    The rows are the conditions on the basis functions of :func:`_basis`, each derivative
    divided by its power of ``lam`` (every entry O(1)), for all ``lams`` at once.
    """
    lam = np.atleast_1d(np.asarray(lams, dtype=float))
    a = 1.0 if end == "spring" else 0.5
    one, zero = np.ones_like(lam), np.zeros_like(lam)
    ea = np.exp(-lam * a)  # the exponential that has decayed across the segment
    ca, sa = np.cos(lam * a), np.sin(lam * a)
    b1 = beta1 / lam**3
    rows = [
        (-one, zero, one, ea),  # W''(0) = 0
        (b1, -one, b1 - 1.0, (1.0 + b1) * ea),  # W'''(0) + beta1 W(0) = 0
    ]
    if end == "spring":
        b2 = beta2 / lam**3
        rows.append((-ca, -sa, ea, one))  # W''(1) = 0
        rows.append((sa - b2 * ca, -ca - b2 * sa, -(1.0 + b2) * ea, one - b2))  # W''' - b2 W
    elif end == "sym":
        rows.append((-sa, ca, -ea, one))  # W'(1/2) = 0
        rows.append((sa, -ca, -ea, one))  # W'''(1/2) = 0
    elif end == "anti":
        rows.append((ca, sa, ea, one))  # W(1/2) = 0
        rows.append((-ca, -sa, ea, one))  # W''(1/2) = 0
    else:  # pragma: no cover - internal
        raise ValueError(f"unknown end condition {end!r}")
    D = np.stack([np.stack(r, axis=-1) for r in rows], axis=1)
    return D / np.max(np.abs(D), axis=2, keepdims=True)


def _boundary_matrix(lam: float, beta1: float, beta2: float, end: str) -> np.ndarray:
    """Row-scaled 4x4 boundary matrix ``D(lam)`` of :func:`_boundary_matrices`."""
    return _boundary_matrices([lam], beta1, beta2, end)[0]


def characteristic_determinant(
    lam: float, beta1: float, beta2: float, end: str = "spring"
) -> float:
    """Row-scaled characteristic determinant at ``lam = k L`` (dimensionless, O(1)).

    ``beta1 = k1 L^3 / (E I)``, ``beta2 = k2 L^3 / (E I)``. Zero exactly at the
    eigenvalues; continuous in ``lam`` with a sign change at every simple root.
    """
    return float(np.linalg.det(_boundary_matrix(lam, beta1, beta2, end)))


def _determinants(lams, beta1: float, beta2: float, end: str) -> np.ndarray:
    """:func:`characteristic_determinant` at every ``lam`` of an array, in one batched call."""
    return np.linalg.det(_boundary_matrices(lams, beta1, beta2, end))


# ---------------------------------------------------------------------------
# root finding


def _scan_grid(lo: float, hi: float, rel: float = 0.01, absolute: float = 0.05) -> np.ndarray:
    """Grid with step min(rel * lam, absolute) from lo to hi (geometric, then uniform)."""
    pts = []
    switch = absolute / rel
    if lo < switch:
        n = int(np.ceil(np.log(min(hi, switch) / lo) / np.log1p(rel))) + 1
        pts.append(lo * (1.0 + rel) ** np.arange(n))
        start = pts[-1][-1]
    else:
        start = lo
    if hi > start:
        n = int(np.ceil((hi - start) / absolute)) + 1
        pts.append(start + absolute * np.arange(n))
    g = np.unique(np.concatenate(pts))
    return g


#: a refined root's bracket is at most 2 (XTOL_REL lam + RTOL lam) wide
XTOL_REL = 1e-15
RTOL = 4 * np.finfo(float).eps


def _refine(f, a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """Roots of the vectorized ``f`` in the brackets ``[a, b]`` (``fa fb < 0``), all at once.

    Illinois regula falsi (the value at the end kept twice in a row is halved), with a
    bisection on every other step whose bracket has not halved since the last check; a
    bracket ends narrower than ``2 (XTOL_REL + RTOL) lam``.
    """
    a, b, fa, fb = (np.array(v, dtype=float) for v in (a, b, fa, fb))
    x = 0.5 * (a + b)
    last = np.zeros(a.size, dtype=int)  # the end replaced on the last step: -1 a, +1 b
    check = b - a  # bracket width at the last check
    done = np.zeros(a.size, dtype=bool)
    for it in range(400):
        done |= (b - a) <= 2.0 * (XTOL_REL + RTOL) * np.abs(x)
        if done.all():
            break
        i = np.flatnonzero(~done)
        ai, bi, fai, fbi = a[i], b[i], fa[i], fb[i]
        with np.errstate(invalid="ignore", divide="ignore"):
            c = (ai * fbi - bi * fai) / (fbi - fai)
        slow = (it % 2 == 1) & (bi - ai > 0.5 * check[i])
        bisect = ~((c > ai) & (c < bi)) | slow
        c = np.where(bisect, 0.5 * (ai + bi), c)
        if it % 2 == 1:
            check[i] = bi - ai
        fc = f(c)
        on_a = np.sign(fc) == np.sign(fai)  # the root lies in [c, b]: c replaces a
        a[i] = np.where(on_a, c, ai)
        b[i] = np.where(on_a, bi, c)
        fa[i] = np.where(on_a, fc, np.where(last[i] == 1, 0.5 * fai, fai))
        fb[i] = np.where(on_a, np.where(last[i] == -1, 0.5 * fbi, fbi), fc)
        last[i] = np.where(on_a, -1, 1)
        x[i] = c
        hit = i[fc == 0.0]
        a[hit] = b[hit] = x[hit]
        done[hit] = True
    return x


def _roots_in(grid: np.ndarray, f) -> list[float]:
    """Roots of the vectorized ``f`` on ``grid`` (ascending): grid points where it is 0, and
    one in every interval where it changes sign (:func:`_refine`)."""
    vals = f(grid)
    fa, fb = vals[:-1], vals[1:]
    change = np.flatnonzero(fa * fb < 0.0)
    roots = list(grid[:-1][fa == 0.0])
    if change.size:
        roots += list(_refine(f, grid[change], grid[change + 1], fa[change], fb[change]))
    return sorted(float(r) for r in roots)


@functools.lru_cache(maxsize=8)
def _fem_pencil(m: float, L: float, EI: float, elements: int) -> np.ndarray:
    """``C0 = L^-1 M' L^-T`` of the chord-split Hermite beam (:func:`.beam.chord_split_pencil`)
    for unit springs, ``K' = L L^T = I2 (+) chol(Kb') chol(Kb')^T``: with springs
    ``k1, k2`` the pencil ``(M', K')`` is the symmetric ``S C0 S``,
    ``S = diag(k1^-1/2, k2^-1/2, 1, ..)``, so only its first two rows and columns change."""
    M, Kb = beam_matrices(m, L, EI, elements)
    _, Mp, Kbb = chord_split_pencil(M, Kb, np.linspace(0.0, L, elements + 1), 0, elements)
    Linv = np.eye(Mp.shape[0])
    Linv[2:, 2:] = scipy.linalg.solve_triangular(
        np.linalg.cholesky(Kbb), np.eye(Kbb.shape[0]), lower=True
    )
    C0 = Linv @ Mp @ Linv.T
    C0 = 0.5 * (C0 + C0.T)
    C0.setflags(write=False)
    return C0


def _fem_lambdas(m: float, L: float, EI: float, k1: float, k2: float, count: int) -> np.ndarray:
    """Coarse FEM eigenvalues lam = k L (upper bounds of the exact ones, to ~1e-9).

    The lowest ``count + 1`` of the beam on end springs (:func:`.beam.spring_beam_eig`'s
    problem, ``max(24, 4 count)`` elements) as the largest eigenvalues ``mu = 1 / w^2`` of
    :func:`_fem_pencil`'s symmetric matrix (absolute error ~eps mu_max: ~1e-9 relative at
    the highest mode kept; a cross-check and scan bounds need no more)."""
    elements = max(24, 4 * count)
    s = np.ones(2 * (elements + 1))
    s[:2] = 1.0 / np.sqrt([k1, k2])
    C = _fem_pencil(m, L, EI, elements) * s[:, None] * s[None, :]
    n = C.shape[0]
    mu = scipy.linalg.eigh(C, eigvals_only=True, subset_by_index=[n - count - 1, n - 1])
    w = np.sqrt(1.0 / mu[::-1])
    return L * (m / L * w**2 / EI) ** 0.25


def _lambdas(
    m: float, L: float, EI: float, k1: float, k2: float, count: int
) -> list[tuple[float, str]]:
    """First ``count`` eigenvalues lam (ascending) with the problem they solve."""
    b1, b2 = k1 * L**3 / EI, k2 * L**3 / EI
    lam_fem = _fem_lambdas(m, L, EI, k1, k2, count)
    lo = 0.5 * lam_fem[0]
    hi = lam_fem[count - 1] * (1 + 1e-3) + 0.05
    ends = ("sym", "anti") if k1 == k2 else ("spring",)
    found: list[tuple[float, str]] = []
    for end in ends:
        f = functools.partial(_determinants, beta1=b1, beta2=b2, end=end)
        found += [(r, end) for r in _roots_in(_scan_grid(lo, hi), f)]
    found.sort()
    # Cross-check with the FEM: every FEM value has an exact root at or just below it.
    for lf in lam_fem[:count]:
        if not any(lf * (1 - 1e-2) <= r <= lf * (1 + 1e-9) for r, _ in found):
            for end in ends:
                f = functools.partial(_determinants, beta1=b1, beta2=b2, end=end)
                new = _roots_in(np.linspace(lf * (1 - 1e-2), lf * (1 + 1e-9), 4001), f)
                found += [(r, end) for r in new if all(abs(r - q) > 1e-12 * r for q, _ in found)]
            found.sort()
    if len(found) < count:
        raise RuntimeError(
            f"analytical root search found {len(found)} of {count} modes "
            f"(k1 L^3/EI = {b1:.3g}, k2 L^3/EI = {b2:.3g})"
        )
    lams = np.array([r for r, _ in found[:count]])
    if np.any(np.diff(lams) <= 0) or not np.allclose(lams, lam_fem[:count], rtol=2e-2):
        raise RuntimeError(
            f"analytical roots {lams} disagree with the FEM estimate {lam_fem[:count]}"
        )
    return found[:count]


# ---------------------------------------------------------------------------
# modes


@dataclass(frozen=True)
class BeamMode:
    """One free mode of the beam on end springs.

    ``omega`` (rad/s), ``lam = k L``. Normalized so that ``rho A int W^2 dx = m``
    (mean of W^2 is 1; W is dimensionless), ``W(0) > 0`` (else ``W'(0) > 0``).
    ``parity`` is +1 / -1 for modes computed on the half beam (symmetric /
    antisymmetric, equal springs) and 0 for the general case.
    """

    omega: float
    lam: float
    length: float
    coeffs: tuple[float, float, float, float]
    parity: int = 0

    def _eval(self, x, deriv: int) -> np.ndarray:
        xi = np.asarray(x, dtype=float) / self.length
        c = np.asarray(self.coeffs)
        scale = self.length**-deriv  # d/dx = (1/L) d/dxi
        if self.parity == 0:
            return scale * (_basis(self.lam, 1.0, xi, deriv) @ c)
        left = xi <= 0.5
        xr = np.where(left, xi, 1.0 - xi)  # reflect the rear half onto the front half
        val = _basis(self.lam, 0.5, xr, deriv) @ c
        mirror = self.parity * (-1.0) ** deriv
        return scale * np.where(left, val, mirror * val)

    def w(self, x, deriv: int = 0) -> np.ndarray:
        """d^deriv W / dx^deriv at ``x`` (m from the front), units 1/m^deriv."""
        return self._eval(x, deriv)

    def w_dd(self, x) -> np.ndarray:
        """Curvature W''(x) (1/m^2); equals V''(x)."""
        return self._eval(x, 2)

    def chord(self, x) -> np.ndarray:
        w0, wl = self._eval(np.array([0.0, self.length]), 0)
        return w0 + (wl - w0) * np.asarray(x, dtype=float) / self.length

    def v(self, x) -> np.ndarray:
        """Chordless shape V(x) = W(x) - chord (dimensionless), V(0) = V(L) = 0."""
        return self._eval(x, 0) - self.chord(x)


def _modes_values(modes: Sequence[BeamMode], x, deriv: int = 0) -> np.ndarray:
    """``d^deriv W_j / dx^deriv`` of every mode at every ``x`` (m): (len(x), len(modes)), one
    vectorized evaluation (the same values as :meth:`BeamMode.w`)."""
    if not modes:
        return np.zeros((np.size(x), 0))
    L = modes[0].length
    xi = np.atleast_1d(np.asarray(x, dtype=float))[:, None] / L
    lam = np.array([md.lam for md in modes])
    parity = np.array([md.parity for md in modes])
    c = np.array([md.coeffs for md in modes])  # (nm, 4)
    half = parity != 0
    a = np.where(half, 0.5, 1.0)
    left = xi <= 0.5
    xr = np.where(half & ~left, 1.0 - xi, xi)  # rear half reflected onto the front half
    cs, sn = np.cos(lam * xr), np.sin(lam * xr)
    e0, e1 = np.exp(-lam * xr), np.exp(-lam * (a - xr))
    trig = [(cs, sn), (-sn, cs), (-cs, -sn), (sn, -cs)][deriv % 4]
    sign0 = -1.0 if deriv % 2 else 1.0
    val = lam**deriv * (
        c[:, 0] * trig[0] + c[:, 1] * trig[1] + c[:, 2] * sign0 * e0 + c[:, 3] * e1
    )
    mirror = parity * (-1.0) ** deriv
    val = np.where(half & ~left, mirror * val, val)
    return L**-deriv * val


def _modes_chordless(modes: Sequence[BeamMode], x) -> np.ndarray:
    """Chordless shapes ``V_j(x)`` of every mode (:meth:`BeamMode.v`): (len(x), len(modes))."""
    if not modes:
        return np.zeros((np.size(x), 0))
    L = modes[0].length
    x = np.atleast_1d(np.asarray(x, dtype=float))
    ends = _modes_values(modes, np.array([0.0, L]))
    return _modes_values(modes, x) - (ends[0] + (ends[1] - ends[0]) * x[:, None] / L)


def _make_modes(roots, b1: float, b2: float, L: float, c: float) -> tuple[BeamMode, ...]:
    """The modes of eigenvalues ``roots`` ((lam, end) pairs), ``omega = c lam^2``, normalized
    (:class:`BeamMode`; the mean square on one composite Gauss-Legendre grid fine enough for
    the highest of them)."""
    if not roots:
        return ()
    parities = {"spring": 0, "sym": 1, "anti": -1}
    raw = []
    for end in dict.fromkeys(e for _, e in roots):
        lams = np.array([lam for lam, e in roots if e == end])
        vt = np.linalg.svd(_boundary_matrices(lams, b1, b2, end))[2]
        raw += [(lam, end, vt[i, -1]) for i, lam in enumerate(lams)]
    raw.sort(key=lambda r: r[0])
    modes = [BeamMode(c * lam**2, lam, L, tuple(v), parities[end]) for lam, end, v in raw]
    x, wt = gauss_legendre(0.0, L, panels=int(np.ceil(raw[-1][0] / 3)) + 2)
    scale = 1.0 / np.sqrt(wt @ _modes_values(modes, x) ** 2 / L)
    w0 = _modes_values(modes, np.array([0.0]))[0]
    slope0 = _modes_values(modes, np.array([0.0]), 1)[0] * L
    ref = np.where(np.abs(w0) * scale > 1e-8, w0, slope0)
    scale = np.where(ref < 0, -scale, scale)
    return tuple(
        BeamMode(md.omega, md.lam, L, tuple(np.asarray(md.coeffs) * s), md.parity)
        for md, s in zip(modes, scale)
    )


#: the root search finds at least this many eigenvalues: the automatic mode count's probe
#: (16 bending modes) and every smaller model of the same beam then share one search
SEARCH_MIN_COUNT = 18


@functools.lru_cache(maxsize=64)
def _searched(m: float, L: float, EI: float, k1: float, k2: float, count: int):
    return tuple(_lambdas(m, L, EI, k1, k2, count))


@functools.lru_cache(maxsize=64)
def _modes_cached(
    m: float, L: float, EI: float, k1: float, k2: float, count: int
) -> tuple[BeamMode, ...]:
    b1, b2 = k1 * L**3 / EI, k2 * L**3 / EI
    c = np.sqrt(EI / (m / L)) / L**2  # omega = c lam^2
    roots = _searched(m, L, EI, k1, k2, max(count, SEARCH_MIN_COUNT))[:count]
    return _make_modes(roots, b1, b2, L, c)


def mode_shapes(vehicle: Vehicle, suspension: Suspension, count: int) -> tuple[BeamMode, ...]:
    """The first ``count`` free modes (ascending frequency), see :class:`BeamMode`.

    Modes 1-2 are the rigid-like (bounce/pitch) ones, 3.. are bending modes.
    Results are cached on (m, L, E I, k1, k2, count); every count up to
    :data:`SEARCH_MIN_COUNT` takes the first roots of one search of that many.
    """
    return _modes_cached(*beam_key(vehicle, suspension), check_count(count))


def beam_frequencies(vehicle: Vehicle, suspension: Suspension, count: int) -> np.ndarray:
    """First ``count`` undamped natural frequencies (rad/s, ascending) of the uniform beam on
    its end springs (the roots of the characteristic determinant).

    For the frequencies of a built model, by any method, use
    :func:`flexride_ros.solver.frequencies.natural_frequencies`.
    """
    return np.array([md.omega for md in mode_shapes(vehicle, suspension, count)])


# ---------------------------------------------------------------------------
# chordless modal basis used by the coupled model


@functools.lru_cache(maxsize=64)
def _chordless_cached(m, L, EI, k1, k2, n, augmented=False) -> ChordlessBasis:
    modes = _modes_cached(m, L, EI, k1, k2, n + 2)
    if not augmented:
        modes = modes[2:]
    x, wt = gauss_legendre(0.0, L, panels=int(np.ceil(modes[-1].lam / 3)) + 4)
    # Augmented: the two added columns are the chordless parts of the rigid-like modes with
    # their projection on the bending shapes removed (the same span), at unit r.m.s. and
    # orthogonal to each other. The raw parts lie ever closer to the span of the bending
    # shapes as n grows: cond(int_vv) 8e9 at n = 16 and 6e12 at n = 38 (the mass check refuses
    # 1e12) against ~1e2 after. The residual is formed on samples, not from the Gram matrix, so
    # its curvature integral does not lose the digits the Gram form would (the first n + 2
    # frequencies stay exact to ~1e-11 on the study's vehicles; with springs of ~1 N/m the
    # residual is tiny and they drift to ~1e-6 at 20-38 modes).
    T = np.eye(len(modes))
    V = _modes_chordless(modes, x)
    if augmented:
        T = augmenting_transform(np.sqrt(wt)[:, None] * V)
        T[:, :2] *= np.sqrt(L)  # unit r.m.s. over the beam, like the bending shapes
    V = V @ T
    Vdd = _modes_values(modes, x, 2) @ T
    arrays = dict(
        int_v=wt @ V,
        int_xv=(wt * x) @ V,
        int_vv=V.T @ (wt[:, None] * V),
        int_ddvv=Vdd.T @ (wt[:, None] * Vdd),
        omegas=np.array([md.omega for md in modes]),
    )
    for a in arrays.values():
        a.setflags(write=False)

    def shapes(xq: np.ndarray) -> np.ndarray:
        return _modes_chordless(modes, xq) @ T

    return ChordlessBasis(
        length=L,
        shape_function=shapes,
        source="augmented" if augmented else "analytical",
        **arrays,
    )


def chordless_basis(
    vehicle: Vehicle, suspension: Suspension, n: int, augmented: bool = False
) -> ChordlessBasis:
    """Chordless shapes of the first ``n`` BENDING modes (free modes 3 .. n+2).

    With ``augmented`` the chordless parts of the two rigid-like modes are added in
    front (free modes 1 .. n+2, each scaled to unit r.m.s.): then every free mode up
    to n+2 lies exactly in the span of ``[1, x, V_1 .. V_{n+2}]`` and the coupled model
    reproduces those frequencies exactly (Rayleigh-Ritz), at the price of two more
    coordinates. That matters when the suspension is stiff against the beam (the
    paper's rig: ``k L^3 / E I ~ 130``), where the plain basis converges slowly.

    Integrals by composite 20-point Gauss-Legendre (one panel per ~3 rad of
    ``k x``), accurate to ~1e-13 relative. Cached on (m, L, E I, k1, k2, n).
    """
    return _chordless_cached(
        *beam_key(vehicle, suspension), check_count(n, "model.flexible_modes"), bool(augmented)
    )
