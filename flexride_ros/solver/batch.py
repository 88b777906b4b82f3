"""Vectorized batch simulation of a :class:`DiscreteModel` (same results as the Stepper).

Convention (architecture.md): the state at ``t_0`` is ``z0`` (default: static equilibrium
for ``u[0]``); row 0 of the result is the instantaneous output at ``t_0`` with zero road
velocity; row ``k >= 1`` is the output after the exact FOH step from ``u[k-1]`` to ``u[k]``
with the left road derivative ``(u[k] - u[k-1]) / dt`` and the accelerations by
``dm.acceleration_output`` (:mod:`.discrete`): with ``"triangle"`` (the default) the 5-tap
kernel on the displacement samples ``h = Hz z~ + Hu u`` (one product for ``h`` per chunk,
then the filter along time; the samples before ``t_0`` continue the initial state with zero
acceleration, or are the ``history`` passed in), with ``"mean"`` the exact means over the
step ``(t_{k-1}, t_k]`` (``(p_k - p_{k-1}) / dt`` of the velocities ``p = Pz z~ + Pu u``);
identical (to rounding) to ``Stepper.step``.

Methods (``method=``):

``"modal"``
    Diagonalize the (balanced) transition ``Phi = V diag(lambda) V^-1``; each modal
    first-order section ``w_k = lambda w_{k-1} + e_k`` runs in ``scipy.signal.lfilter``
    (complex coefficients, one section per conjugate pair, real sections for real poles),
    the inputs are projected with one matrix product and the outputs are one real GEMM.
    Refused when ``cond(V)`` exceeds ``cond_limit`` (near-defective poles).
``"blocked"``
    Exact recursion in real arithmetic, blocked: a local zero-state recursion inside blocks
    of length ``L ~ sqrt(chunk)``, vectorized across blocks, then block-start states with
    ``Phi^L``, then ``Phi^j`` corrections.  About ``3 sqrt(chunk)`` numpy calls per chunk;
    no eigen-decomposition, so robust for repeated / critically damped poles.
``"dlsim"``
    ``scipy.signal.dlsim`` on the equivalent standard-form system (a Python loop per
    sample; slow, kept as a reference and for the benchmark).
``"auto"`` (default)
    ``"modal"`` if the eigenvector matrix is well conditioned, else ``"blocked"``.

Long runs are processed in chunks of ``chunk`` samples, so temporaries stay at
``O(chunk * n_state)``; only the result (N, ny) is allocated in full (or passed as ``out``).
Products along the time axis are issued in BLAS-single-threaded blocks (see
``_BLAS_BLOCK_MNK``). ``"auto"`` prefers modal because it is the fastest of the methods on
the ride models (docs/measurements.md, "Batch method"; ``make bench``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
import scipy.linalg

from .discrete import HISTORY_LENGTH, TRIANGLE_TAPS, DiscreteModel
from .names import NamedColumns, names_summary

__all__ = ["BatchResult", "simulate_batch", "modal_decomposition", "METHODS"]

METHODS = ("auto", "modal", "blocked", "dlsim")


@dataclass(frozen=True, eq=False)
class BatchResult(NamedColumns):
    """Result of :func:`simulate_batch`.

    Attributes
    ----------
    outputs : (N, ny) outputs; row k at time ``t0 + k dt``.
    names : output names (columns), units : their SI units.
    dt : sample time (s); time : (N,) sample times (s).
    final_state : physical state ``[q, q']`` at the last sample.
    final_input : last input row ``u[N-1]`` (m).
    method : the method actually used.
    final_history : (3, nh) displacement history of the triangle rows at the last sample,
        ``h_{N-1-j} - h_{N-1}`` for j = 3, 2, 1 (relative to the last sample: in a run
        continued from ``final_state`` with ``history=final_history`` the restart's rounding of
        the slow displacement is a common offset, which the kernel ignores); None when no
        triangle row was computed.
    """

    outputs: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    dt: float
    time: np.ndarray
    final_state: np.ndarray
    final_input: np.ndarray
    method: str
    final_history: np.ndarray | None = None

    # index(name), get(name) / result[name] -> the column (a view, shape (N,)): NamedColumns

    def __repr__(self) -> str:
        n = len(self.time)
        span = f", t={self.time[0]:g}..{self.time[-1]:g} s" if n else ""
        return (
            f"BatchResult(samples={n}, outputs={names_summary(self.names)}, "
            f"dt={self.dt:g} s{span}, "
            f"method={self.method})"
        )

    def to_pandas(self):
        """The outputs as a ``pandas.DataFrame``: one column per output, indexed by ``time_s``.

        The frame copies the data (pandas owns it); units are in ``frame.attrs["units"]``
        (name -> SI unit). Needs pandas (``pip install pandas``).
        """
        import pandas as pd

        frame = pd.DataFrame(
            np.array(self.outputs),
            columns=list(self.names),
            index=pd.Index(np.array(self.time), name="time_s"),
        )
        frame.attrs["units"] = dict(zip(self.names, self.units))
        frame.attrs["dt_s"] = self.dt
        return frame


@dataclass(frozen=True, eq=False)
class ModalDecomposition:
    """Real-arithmetic modal form of ``Phi``.

    ``n_real`` real poles then ``n_pair`` conjugate pairs (one representative, Im > 0).
    Modal coordinates ``w = W z~`` (complex, one per kept pole); with the real stacked
    coordinate ``s = [w_real, Re w_pair, Im w_pair]`` the shifted state is ``z~ = R s``.
    """

    lam: np.ndarray  # (n_real + n_pair,) complex, real poles first
    W: np.ndarray  # (n_real + n_pair, nz) rows of V^-1 for the kept poles
    R: np.ndarray  # (nz, nz) real reconstruction z~ = R s
    n_real: int
    n_pair: int
    cond: float  # 2-norm condition number of the (balanced) eigenvector matrix


def modal_decomposition(Phi: np.ndarray) -> ModalDecomposition:
    """Eigen-decomposition of a real transition matrix in real stacked form.

    ``Phi`` is balanced first (``scipy.linalg.matrix_balance``): the state mixes metres,
    radians, modal units and their rates, and an unbalanced ``cond(V)`` mostly measures
    that scaling, not the closeness to a defective matrix.
    """
    Phi = np.asarray(Phi, dtype=float)
    Pb, T = scipy.linalg.matrix_balance(Phi, permute=False)
    lam, Vb = scipy.linalg.eig(Pb)
    cond = float(np.linalg.cond(Vb))
    V = T @ Vb
    nz = Phi.shape[0]
    if not math.isfinite(cond):
        return ModalDecomposition(lam, np.zeros((0, nz)), np.eye(nz), 0, 0, math.inf)
    Winv = np.linalg.solve(V, np.eye(nz))
    # LAPACK geev returns real poles with Im exactly 0 and conjugate pairs adjacent.
    real = np.flatnonzero(lam.imag == 0.0)
    pos = np.flatnonzero(lam.imag > 0.0)
    if 2 * len(pos) + len(real) != nz:
        return ModalDecomposition(lam, np.zeros((0, nz)), np.eye(nz), 0, 0, math.inf)
    keep = np.concatenate([real, pos])
    R = np.hstack([V[:, real].real, 2.0 * V[:, pos].real, -2.0 * V[:, pos].imag])
    return ModalDecomposition(lam[keep], Winv[keep], R, len(real), len(pos), cond)


def _check_u(dm: DiscreteModel, u) -> np.ndarray:
    arr = np.asarray(u, dtype=float)
    m = dm.n_inputs
    if arr.ndim == 1 and m == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != m or arr.shape[0] < 1:
        raise ValueError(
            f"u must have shape (N, {m}) [{', '.join(dm.input_names)}] with N >= 1, "
            f"got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("u holds non-finite values")
    return np.ascontiguousarray(arr)


# ---- state fillers ------------------------------------------------------------------------
# Each method is a generator that, for every chunk of samples k0..k1-1 (k0 >= 1), writes the
# transposed work buffer XT = [s_k; u_k; u_{k-1}] (columns k0..k1-1, rows nz + 2m), with the
# real stacked state s_k (z~_k = R s_k), and yields (k0, k1).  XT is preallocated once by the
# caller; rows are contiguous, so the lfilter outputs are written without strides.  Other
# large temporaries are preallocated once per run as well: first-touch page faults of fresh
# arrays cost more than the arithmetic (docs/measurements.md, "Batch buffers").


def _chunks(N: int, chunk: int) -> Iterator[tuple[int, int]]:
    for k0 in range(1, N, chunk):
        yield k0, min(N, k0 + chunk)


# BLAS threading: OpenBLAS splits a GEMM over threads once m*n*k exceeds a threshold. On a
# small machine shared with other processes the threaded tall-skinny GEMM is much slower and
# erratic (docs/measurements.md, "Batch BLAS blocks"). Products along the long time axis are
# therefore issued in blocks kept well under the threshold (m*n*k <= 2^16, complex counted
# 4x), which OpenBLAS runs on the calling thread.
_BLAS_BLOCK_MNK = 1 << 16


def _mm_tall(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B`` for tall ``A`` (L, k) and small ``B`` (k, c), in row blocks."""
    cost = A.shape[1] * B.shape[1] * (4 if np.iscomplexobj(A) or np.iscomplexobj(B) else 1)
    step = max(32, _BLAS_BLOCK_MNK // max(1, cost))
    for i in range(0, A.shape[0], step):
        np.matmul(A[i : i + step], B, out=out[i : i + step])


def _mm_wide(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B`` for small ``A`` (p, k) and wide ``B`` (k, L), in column blocks."""
    cost = A.shape[0] * A.shape[1] * (4 if np.iscomplexobj(A) or np.iscomplexobj(B) else 1)
    step = max(32, _BLAS_BLOCK_MNK // max(1, cost))
    for i in range(0, B.shape[1], step):
        np.matmul(A, B[:, i : i + step], out=out[:, i : i + step])


def _fill_inputs(XT: np.ndarray, u: np.ndarray, k0: int, k1: int, nz: int) -> None:
    m = u.shape[1]
    XT[nz : nz + m, : k1 - k0] = u[k0:k1].T
    XT[nz + m :, : k1 - k0] = u[k0 - 1 : k1 - 1].T


def _modal_states(
    md: ModalDecomposition, dm: DiscreteModel, u: np.ndarray, zt0: np.ndarray, XT: np.ndarray
) -> Iterator[tuple[int, int]]:
    import scipy.signal

    nr, npair = md.n_real, md.n_pair
    nz = dm.n_state
    chunk = XT.shape[1]
    # Drive e_k = P1 u_k + P0 u_{k-1} = P [u_k; u_{k-1}], one product per chunk.
    P = np.hstack([md.W @ dm.G1, md.W @ dm.G0])
    e = np.empty((nr + npair, chunk), dtype=complex)
    w = md.W @ zt0  # modal state at the sample before the chunk
    lam = md.lam
    a_real = [np.array([1.0, -lam[i].real]) for i in range(nr)]
    a_cplx = [np.array([1.0, -lam[i]]) for i in range(nr, nr + npair)]
    one = np.array([1.0])
    for k0, k1 in _chunks(len(u), chunk):
        n = k1 - k0
        _fill_inputs(XT, u, k0, k1, nz)
        _mm_wide(P, XT[nz:, :n], e[:, :n])
        for i in range(nr):
            y, _ = scipy.signal.lfilter(
                one, a_real[i], e[i, :n].real, zi=[lam[i].real * w[i].real]
            )
            XT[i, :n] = y
            w[i] = y[-1]
        for j in range(npair):
            i = nr + j
            y, _ = scipy.signal.lfilter(one, a_cplx[j], e[i, :n], zi=[lam[i] * w[i]])
            XT[nr + j, :n] = y.real
            XT[nr + npair + j, :n] = y.imag
            w[i] = y[-1]
        yield k0, k1


def _matrix_powers(Phi: np.ndarray, L: int) -> np.ndarray:
    """``P[j] = Phi^(j+1)`` for j = 0..L-1 (repeated products: error ~ j eps)."""
    P = np.empty((L,) + Phi.shape)
    P[0] = Phi
    for j in range(1, L):
        np.matmul(P[j - 1], Phi, out=P[j])
    return P


def _blocked_states(
    dm: DiscreteModel, u: np.ndarray, zt0: np.ndarray, XT: np.ndarray
) -> Iterator[tuple[int, int]]:
    Phi, nz = dm.Phi, dm.n_state
    chunk = XT.shape[1]
    L = max(8, int(math.sqrt(chunk)))
    P = _matrix_powers(Phi, L)  # P[j] = Phi^(j+1)
    G = np.hstack([dm.G1, dm.G0])  # drive d_k = G [u_k; u_{k-1}]
    nbmax = -(-chunk // L)
    # Column layout: d[:, b, j] is sample j of block b.
    d = np.empty((nz, nbmax * L))
    tmp = np.empty((nz, nbmax))
    starts = np.empty((nz, nbmax))
    z = zt0.copy()
    for k0, k1 in _chunks(len(u), chunk):
        n = k1 - k0
        nb = -(-n // L)
        _fill_inputs(XT, u, k0, k1, nz)
        _mm_wide(G, XT[nz:, :n], d[:, :n])
        d[:, n : nb * L] = 0.0
        d3 = d[:, : nb * L].reshape(nz, nb, L)
        # Local zero-state response inside each block, all blocks at once (in place).
        for j in range(1, L):
            np.matmul(Phi, d3[:, :, j - 1], out=tmp[:, :nb])
            d3[:, :, j] += tmp[:, :nb]
        # State at each block start (a short sequential recursion over blocks).
        PL = P[L - 1]
        for b in range(nb):
            starts[:, b] = z
            z = PL @ z + d3[:, b, L - 1]
        # z~ inside block b at offset j: Phi^(j+1) z_start(b) + local(b, j).
        for j in range(L):
            np.matmul(P[j], starts[:, :nb], out=tmp[:, :nb])
            d3[:, :, j] += tmp[:, :nb]
        XT[:nz, :n] = d[:, :n]
        z = d[:, n - 1].copy()
        yield k0, k1


def _dlsim_states(
    dm: DiscreteModel, u: np.ndarray, zt0: np.ndarray, XT: np.ndarray
) -> Iterator[tuple[int, int]]:
    # Standard form: xi_k = z~_k - G1 u_k  ->  xi_{k+1} = Phi xi_k + (G0 + Phi G1) u_k.
    import scipy.signal

    nz, m = dm.n_state, dm.n_inputs
    if len(u) < 2:
        return
    Bd = dm.G0 + dm.Phi @ dm.G1
    sysd = (dm.Phi, Bd, np.eye(nz), np.zeros((nz, m)), dm.dt)
    _, _, xi = scipy.signal.dlsim(sysd, u, x0=zt0 - dm.G1 @ u[0])
    zt = xi + u @ dm.G1.T
    for k0, k1 in _chunks(len(u), XT.shape[1]):
        _fill_inputs(XT, u, k0, k1, nz)
        XT[:nz, : k1 - k0] = zt[k0:k1].T
        yield k0, k1


# ---- public entry point -----------------------------------------------------------------


def _check_arguments(dm: DiscreteModel, method: str, chunk) -> int:
    """``chunk`` as an int, after checking ``dm``, ``method`` and ``chunk`` (TypeError,
    ValueError)."""
    if not isinstance(dm, DiscreteModel):
        raise TypeError(f"dm must be a DiscreteModel, got {type(dm).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if int(chunk) != chunk or chunk < 16:
        raise ValueError(f"chunk must be an integer >= 16, got {chunk!r}")
    return int(chunk)


def _choose_method(
    dm: DiscreteModel, method: str, cond_limit: float
) -> tuple[str, ModalDecomposition | None]:
    """``(method used, modal decomposition or None)``: ``"auto"`` is ``"modal"`` while
    ``cond(V) <= cond_limit``, else ``"blocked"``; an explicit ``"modal"`` over the limit
    raises ValueError."""
    if method not in ("auto", "modal"):
        return method, None
    md = modal_decomposition(dm.Phi)
    if md.cond <= cond_limit:
        return "modal", md
    if method == "modal":
        raise ValueError(
            f"method='modal': eigenvector matrix of Phi is ill-conditioned "
            f"(cond {md.cond:.3g} > cond_limit {cond_limit:.3g}); use 'blocked'"
        )
    return "blocked", md


def _output_array(out: np.ndarray | None, N: int, ny: int) -> np.ndarray:
    """A fresh (N, ny) array, or ``out`` when it is a writeable C-contiguous float64 array of
    that shape (else ValueError)."""
    if out is None:
        return np.empty((N, ny))
    if (
        not isinstance(out, np.ndarray)
        or out.shape != (N, ny)
        or out.dtype != np.float64
        or not out.flags.c_contiguous
        or not out.flags.writeable
    ):
        raise ValueError(
            f"out must be a writeable C-contiguous float64 array of shape "
            f"({N}, {ny}), got {getattr(out, 'shape', type(out))}"
        )
    return out


def _stepped_state(md: ModalDecomposition | None, zt: np.ndarray) -> np.ndarray:
    """The state ``zt`` as the stepping generators carry it: real modal coordinates (real
    modes, then the real and imaginary parts of the complex ones) with ``md``, else ``zt``."""
    if md is None:
        return zt
    w = md.W @ zt
    return np.concatenate([w[: md.n_real].real, w[md.n_real :].real, w[md.n_real :].imag])


class _MeanRows:
    """The step-mean rows among the requested outputs of one batch run: the velocities
    ``p_k = [s_k; u_k]^T Gp`` per chunk, whose differences / dt are added to their columns.
    ``P[0]`` holds ``p`` at the sample before the chunk."""

    def __init__(self, dm, rows, md, R, zt0, u0, chunk) -> None:
        pos = {r: i for i, r in enumerate(dm.mean_rows)}
        self.cols = [j for j, r in enumerate(rows) if r in pos]
        if not self.cols:
            return
        sel = [pos[rows[j]] for j in self.cols]
        self.Gp = np.vstack([(dm.Pz[sel] @ R).T, dm.Pu[sel].T])
        self.P = np.empty((chunk + 1, len(self.cols)))
        # p at t_0 through the same product as the later samples (the large feed-through parts of
        # Pz z~ and Pu u cancel; the same rounding path keeps their difference consistent)
        self.P[0] = np.concatenate([_stepped_state(md, zt0), u0]) @ self.Gp
        self.inv_dt = 1.0 / dm.dt

    def add(self, X: np.ndarray, Y: np.ndarray) -> None:
        """Add the step means of the chunk ``X = [s_k; u_k]`` (nz + m, n) to its rows ``Y``."""
        n, P = X.shape[1], self.P
        _mm_tall(X.T, self.Gp, P[1 : n + 1])
        Y[:, self.cols] += (P[1 : n + 1] - P[:n]) * self.inv_dt
        P[0] = P[n]


class _TriangleRows:
    """The triangle rows among the requested outputs of one batch run (:mod:`.discrete`):
    ``h_k = [s_k; u_k]^T Gh`` per chunk, then the 5-tap kernel along time, added to their
    columns. ``H`` holds the four samples before the chunk in its first rows."""

    def __init__(self, dm, rows, md, R, zt0, z0, u0, chunk, history) -> None:
        pos = {r: i for i, r in enumerate(dm.triangle_rows)}
        self.cols = [j for j, r in enumerate(rows) if r in pos]
        if not self.cols:
            return
        nh, L = dm.history_size, HISTORY_LENGTH
        self.C = (dm.Ch[[pos[rows[j]] for j in self.cols]] / dm.dt**2).T  # (nh, cols)
        self.Gh = np.vstack([(dm.Hz @ R).T, dm.Hu.T])
        self.H = np.empty((chunk + L, nh))
        self.T = np.empty((chunk, nh))
        self.tmp = np.empty((chunk, nh))
        self.Yt = np.empty((chunk, len(self.cols)))
        # h_0 through the same product as the later samples (the kernel differences them)
        self.H[L - 1] = np.concatenate([_stepped_state(md, zt0), u0]) @ self.Gh
        if history is None:  # zero acceleration before t_0 (DiscreteModel.start_history)
            start = dm.start_history(z0, u0)
            offsets = start[: L - 1] - start[L - 1]
        else:
            offsets = np.asarray(history, dtype=float)
            if offsets.shape != (L - 1, nh) or not np.all(np.isfinite(offsets)):
                raise ValueError(
                    f"history must be a finite ({L - 1}, {nh}) array (a BatchResult's "
                    f"final_history), got {offsets.shape}"
                )
        self.H[: L - 1] = self.H[L - 1] + offsets

    def add(self, X: np.ndarray, Y: np.ndarray) -> None:
        """Add the triangle terms of the chunk ``X = [s_k; u_k]`` (nz + m, n) to its rows ``Y``
        (n, ny), then keep its last four samples."""
        n, L, H, T, tmp = X.shape[1], HISTORY_LENGTH, self.H, self.T, self.tmp
        _mm_tall(X.T, self.Gh, H[L : L + n])
        np.multiply(H[L : L + n], TRIANGLE_TAPS[0], out=T[:n])
        for j in range(1, L + 1):  # h_{k-j}
            np.multiply(H[L - j : L + n - j], TRIANGLE_TAPS[j], out=tmp[:n])
            T[:n] += tmp[:n]
        _mm_tall(T[:n], self.C, self.Yt[:n])
        Y[:, self.cols] += self.Yt[:n]
        H[:L] = H[n : n + L].copy()  # may overlap when n < L

    def final_history(self) -> np.ndarray:
        L = HISTORY_LENGTH
        return self.H[: L - 1] - self.H[L - 1]


def simulate_batch(
    dm: DiscreteModel,
    u,
    z0=None,
    *,
    t0: float = 0.0,
    names: Sequence[str] | None = None,
    method: str = "auto",
    chunk: int = 1 << 16,
    cond_limit: float = 1e6,
    out: np.ndarray | None = None,
    history=None,
) -> BatchResult:
    """Simulate ``dm`` over the road samples ``u`` (N, m) in metres.

    Parameters
    ----------
    dm : discrete model (sample time ``dm.dt``).
    u : (N, m) road inputs, row k at ``t0 + k dt`` (a 1-D array is accepted when m = 1).
    z0 : physical initial state ``[q, q']`` at ``t0``; default static equilibrium for ``u[0]``.
    t0 : time of row 0 (s).
    names : optional subset of output names (in that order) to compute; default all.
    method : ``"auto"`` | ``"modal"`` | ``"blocked"`` | ``"dlsim"`` (module docstring).
    chunk : samples per processing chunk (bounds the temporaries).
    cond_limit : largest accepted ``cond(V)`` for ``"modal"`` (``"auto"`` falls back to
        ``"blocked"``, explicit ``"modal"`` raises ValueError).
    out : optional preallocated C-contiguous float64 (N, ny) array for the outputs (reused
        across runs it saves the first-touch page faults of a fresh large array).
    history : (3, nh) displacement history of the triangle rows before row 0, relative to row 0
        (``final_history`` of the run this one continues from its ``final_state``); default:
        the initial state continued with zero acceleration (:mod:`.discrete`).

    Returns
    -------
    BatchResult with ``outputs`` (N, ny): row 0 the output at ``t0`` (u' = 0), rows 1..
    equal to the Stepper's outputs for ``u[1..]``.
    """
    chunk = _check_arguments(dm, method, chunk)
    u = _check_u(dm, u)
    N, m = u.shape
    z0 = dm.static_state(u[0]) if z0 is None else dm.check_state(z0, "z0")
    zt0 = z0 - dm.B1 @ u[0]

    rows = list(range(dm.n_outputs)) if names is None else [dm.index(n) for n in names]
    out_names = tuple(dm.output_names[r] for r in rows)
    units = tuple(dm.output_units[r] for r in rows)
    Sz, Su, Sdu = dm.Sz[rows], dm.Su[rows], dm.Sdu[rows] / dm.dt
    used, md = _choose_method(dm, method, cond_limit)

    nz = dm.n_state
    XT = np.empty((nz + 2 * m, min(chunk, max(N - 1, 1))))  # [s_k; u_k; u_{k-1}]
    if used == "modal":
        R = md.R
        gen = _modal_states(md, dm, u, zt0, XT)
    else:
        R = np.eye(nz)
        gen = (_blocked_states if used == "blocked" else _dlsim_states)(dm, u, zt0, XT)

    # One GEMM per chunk: y_k = [s_k; u_k; u_{k-1}]^T G; step-mean and triangle rows add a second
    # product on [s_k; u_k] (velocities, displacements) and its difference or 5-tap filter.
    G = np.vstack([(Sz @ R).T, (Su + Sdu).T, (-Sdu).T])
    Y = _output_array(out, N, len(rows))
    Y[0] = dm.Cz[rows] @ zt0 + dm.Ds[rows] @ u[0]  # instantaneous, zero road velocity
    ms = md if used == "modal" else None
    mean = _MeanRows(dm, rows, ms, R, zt0, u[0], XT.shape[1])
    tri = _TriangleRows(dm, rows, ms, R, zt0, z0, u[0], XT.shape[1], history)
    extra = [a for a in (mean, tri) if a.cols]
    s_last = None
    for k0, k1 in gen:
        n = k1 - k0
        _mm_tall(XT[:, :n].T, G, Y[k0:k1])
        for a in extra:
            a.add(XT[: nz + m, :n], Y[k0:k1])
        s_last = XT[:nz, n - 1].copy()
    zt_final = zt0 if s_last is None else R @ s_last
    z_final = zt_final + dm.B1 @ u[-1]
    time = t0 + dm.dt * np.arange(N)
    return BatchResult(
        outputs=Y,
        names=out_names,
        units=units,
        dt=dm.dt,
        time=time,
        final_state=z_final,
        final_input=u[-1].copy(),
        method=used,
        final_history=tri.final_history() if tri.cols else None,
    )
