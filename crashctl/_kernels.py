"""Compiled numerical kernels: polynomial roots, event search, fit responses and steps.

Everything numba compiles lives in this one module because numba's on-disk
cache is keyed by the source file of each function only: a kernel that
calls a function from another module would keep running the old compiled
code after that module changed.

The kernels replace loops that numpy can only run as many small array
operations (a fit's few parameter sets per iteration) or with every item
paying for the slowest one (a sweep's event searches, whose scans stop at
different points for different designs).
"""

import os
import sys

import numpy as np
from numba import njit
from numba.core import caching, config


def _user_cache_dir():
    """The per-user cache folder of crashctl's compiled kernels."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or os.path.expanduser("~")
    elif sys.platform == "darwin":
        base = os.path.join(os.path.expanduser("~"), "Library", "Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "crashctl", "numba")


def _in_package(py_file):
    """Whether `py_file` is a source file of crashctl (kernels elsewhere keep numba's rules)."""
    package = os.path.dirname(os.path.abspath(__file__))
    return os.path.commonpath([package, os.path.abspath(py_file)]) == package


# numba caches next to the source file when it can write there, which for an
# installed package is site-packages: a later uninstall leaves that folder
# behind, and Python then takes it for an empty namespace package. So this
# module's kernels go to a per-user cache instead (numba's own NUMBA_CACHE_DIR,
# when a user sets it, still wins).
try:
    class _UserCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(_user_cache_dir(),
                                            self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR or not _in_package(py_file):
                return None
            return super().from_function(py_func, py_file)

    if _UserCacheLocator not in caching.CacheImpl._locator_classes:
        caching.CacheImpl._locator_classes.insert(1, _UserCacheLocator)
except AttributeError:  # a numba without these internals: its user-wide cache folder
    if not config.CACHE_DIR:
        config.CACHE_DIR = _user_cache_dir()

_JIT = dict(cache=True, nogil=True, error_model="numpy")
_EPS = np.finfo(float).eps


# ---------------------------------------------------------------------------
# roots and values of small monic polynomials
#
# Characteristic polynomials have degree 1 to 4. Degrees up to 3 are solved
# in closed form (the stable quadratic formula; for the cubic one real root
# from Cardano or the trigonometric form, the others from the remaining
# quadratic), higher degrees by the eigenvalues of the companion matrix;
# then Newton polishing, close pairs re-solved from their local quadratic
# model. Every root is exactly real or one of an exactly conjugate pair. A
# zero constant term gives an exact zero root (the Maxwell model's
# permanent set).

@njit(**_JIT)
def horner(coef, x):
    """Value, first and second derivative at x of the polynomial coef (highest power first)."""
    f = 0j
    d1 = 0j
    d2 = 0j
    for a in coef:
        d2 = d2 * x + d1
        d1 = d1 * x + f
        f = f * x + a
    return f, d1, 2.0 * d2


@njit(**_JIT)
def _finite(a):
    """Whether every entry of the 1-d array a is finite."""
    for i in range(a.size):
        if not np.isfinite(a[i]):
            return False
    return True


@njit(**_JIT)
def _finite2(a):
    """Whether every entry of the 2-d array a is finite."""
    for i in range(a.shape[0]):
        if not _finite(a[i]):
            return False
    return True


@njit(**_JIT)
def _polish(den, r, steps):
    """Newton steps on den at r, each kept only if it lowers |den(r)|.

    At a (nearly) repeated root both den and its derivative are rounding
    noise, and an unchecked step would throw the root far away.
    """
    f, df, _ = horner(den, r)
    for _ in range(steps):
        if abs(df) == 0:
            break
        new = r - f / df
        f_new, df_new, _ = horner(den, new)
        if not abs(f_new) < abs(f):
            break
        r, f, df = new, f_new, df_new
    return r


@njit(**_JIT)
def _cubic(a, b, c, out):
    """Roots of s^3 + a s^2 + b s + c into out[0:3].

    One real root r from the closed forms (Cardano's cancellation-free
    branch, or the largest of the trigonometric form's three), polished by
    real Newton steps; the other two from the quadratic s^2 + beta s + gamma
    that remains, with gamma = -c / r and beta from whichever of a = beta - r
    and b = gamma - r beta does not cancel. Only r has to come from the
    discriminant's branch, so its rounding (when one root is far larger
    than the others) cannot turn a complex pair real or a real pair complex.
    """
    p = b - a * a / 3
    q = 2 * a ** 3 / 27 - a * b / 3 + c
    disc = (q / 2) ** 2 + (p / 3) ** 3
    if disc > 0:
        u = np.cbrt(-q / 2 - np.copysign(np.sqrt(disc), q))
        r = (u - p / (3 * u) if u != 0 else 0.0) - a / 3
    else:
        mp = -p / 3
        rad = 2 * np.sqrt(max(mp, 0.0))
        arg = (3 * q / (2 * p)) * np.sqrt(1 / max(mp, 1e-300)) if p != 0 else 0.0
        phi = np.arccos(min(max(arg, -1.0), 1.0)) / 3
        r = 0.0
        for k in range(3):
            x = rad * np.cos(phi - 2 * np.pi * k / 3) - a / 3
            if abs(x) > abs(r):
                r = x
    f = ((r + a) * r + b) * r + c
    for _ in range(4):
        df = (3 * r + 2 * a) * r + b
        if df == 0:
            break
        new = r - f / df
        f_new = ((new + a) * new + b) * new + c
        if not abs(f_new) < abs(f):
            break
        r, f = new, f_new
    if r != 0 and r * r >= abs(c / r):
        # r dominates: a = beta - r cancels
        gamma = -c / r
        beta = (gamma - b) / r
    else:
        beta = a + r
        gamma = b + r * beta
    # s^2 + beta s + gamma, by the stable quadratic formula
    d = beta * beta - 4 * gamma
    out[0] = r + 0j
    if d >= 0:
        h = -0.5 * (beta + np.copysign(np.sqrt(d), beta))
        out[1] = h + 0j
        out[2] = (gamma / h if h != 0 else 0.0) + 0j
    else:
        im = 0.5 * np.sqrt(-d)
        out[1] = complex(-0.5 * beta, im)
        out[2] = complex(-0.5 * beta, -im)


@njit(**_JIT)
def _split_close_pairs(den, r):
    """Re-solve close pairs of roots from the local quadratic model, in place.

    The closed forms and the companion eigenvalues place two roots a
    relative distance delta apart only to about eps / delta, and Newton
    cannot separate them (the derivative vanishes between them). At their
    real midpoint m the Taylor model den(m) + den'(m) x + den''(m) x^2 / 2 = 0
    gives both, real or exactly conjugate, to the rounding of den(m); Newton
    then polishes each. Pairs are taken closest first; a third root just as
    close (a near-triple root) leaves its pair alone.
    """
    n = r.size
    done = 0  # bit mask of the roots already paired
    for _ in range(n // 2):
        best, bi, bj = np.inf, -1, -1
        for i in range(n):
            for j in range(i + 1, n):
                if (done >> i) & 1 or (done >> j) & 1:
                    continue
                g = abs(r[i] - r[j]) / max(abs(r[i]), abs(r[j]), 1e-300)
                if g < best:
                    best, bi, bj = g, i, j
        if not best < 1e-3:
            return
        done |= (1 << bi) | (1 << bj)
        if r[bi].imag + r[bj].imag != 0:
            continue
        mid = 0.5 * (r[bi].real + r[bj].real)
        # the model holds near the pair only: the other roots must be far away
        far = np.inf
        for o in range(n):
            if o != bi and o != bj:
                far = min(far, abs(r[o] - mid))
        if not far > 1e2 * abs(r[bi] - r[bj]):
            continue
        f, f1, f2 = horner(den, mid + 0j)
        A, B, C = 0.5 * f2.real, f1.real, f.real
        if A == 0:
            continue
        disc = B * B - 4 * A * C
        if disc >= 0:
            q = -0.5 * (B + np.copysign(np.sqrt(disc), B))
            new_i = mid + q / A + 0j
            new_j = mid + (C / q if q != 0 else 0.0) + 0j
        else:
            im = np.sqrt(-disc) / (2 * abs(A))
            re = -B / (2 * A)
            new_i, new_j = complex(mid + re, im), complex(mid + re, -im)
        if max(abs(new_i - mid), abs(new_j - mid)) > 0.1 * far:
            continue
        r[bi] = _polish(den, new_i, 2)
        r[bj] = _polish(den, new_j, 2)


@njit(**_JIT)
def monic_roots(den, out):
    """Roots of the monic polynomial den (n+1,) into out (n,) complex.

    Each root is exactly real or one of an exactly conjugate pair (Newton
    steps on a real polynomial keep that symmetry), so sums over the roots
    may keep one of each pair.
    """
    n = den.size - 1
    zeros = 0
    while zeros < n - 1 and den[n - zeros] == 0:
        zeros += 1
    m = n - zeros
    for k in range(m, n):
        out[k] = 0j
    if m == 1:
        out[0] = -den[1] + 0j
    elif m == 2:
        b, c = den[1], den[2]
        disc = b * b - 4 * c
        sq = np.sqrt(abs(disc))
        if disc >= 0:
            # stable real pair: q = -(b + sign(b) sqrt(disc))/2, roots q and c/q
            q = -0.5 * (b + np.copysign(sq, b))
            out[0] = q + 0j
            out[1] = (c / q if q != 0 else 0.0) + 0j
        else:
            out[0] = complex(-0.5 * b, 0.5 * sq)
            out[1] = complex(-0.5 * b, -0.5 * sq)
    elif m == 3:
        _cubic(den[1], den[2], den[3], out)
        for k in range(3):
            out[k] = _polish(den[:4], out[k], 2)
        _split_close_pairs(den[:4], out)
    else:
        comp = np.zeros((m, m), np.complex128)
        for j in range(m):
            comp[0, j] = -den[j + 1]
        for j in range(1, m):
            comp[j, j - 1] = 1.0
        ev = np.linalg.eigvals(comp)
        for k in range(m):
            out[k] = _polish(den[:m + 1], ev[k], 2)
        _conjugate_pairs(out[:m])
        _split_close_pairs(den[:m + 1], out[:m])


@njit(**_JIT)
def _conjugate_pairs(r):
    """Make the roots of a real polynomial exactly real or exactly conjugate, in place.

    The complex eigensolver gives a conjugate pair only to rounding and a
    real root with a rounding-size imaginary part. A root above the real
    axis and one below are paired, closest mirror images first, while the
    one is nearer the other's mirror image than the real axis (so a double
    complex pair, split by the eigensolver, still pairs up, and two real
    roots never do); the roots left unpaired are real.
    """
    n = r.size
    paired = 0  # bit mask
    for _ in range(n // 2):
        best, bi, bj = np.inf, -1, -1
        for i in range(n):
            if (paired >> i) & 1 or r[i].imag <= 0:
                continue
            for j in range(n):
                if (paired >> j) & 1 or r[j].imag > 0 or j == i:
                    continue
                d = abs(r[j] - np.conj(r[i]))
                if d < best:
                    best, bi, bj = d, i, j
        if bi < 0 or not best < min(r[bi].imag, -r[bj].imag):
            break
        re = 0.5 * (r[bi].real + r[bj].real)
        im = 0.5 * (r[bi].imag - r[bj].imag)
        r[bi], r[bj] = complex(re, im), complex(re, -im)
        paired |= (1 << bi) | (1 << bj)
    for i in range(n):
        if not (paired >> i) & 1:
            r[i] = r[i].real + 0j


# ---------------------------------------------------------------------------
# events of a residue expansion (crashctl.sweep)
#
# Every design's crush is a short residue expansion ``x(t) = Re sum_k R_k
# exp(p_k t)`` (one pole of each conjugate pair, with twice its residue). The
# events are zeros of its derivatives: the velocity's for the maximum crush,
# the acceleration's for separation, the jerk's for the deceleration's local
# maxima. Each is bracketed on a design-scaled grid (powers of ``exp(p h)``
# by products) and then found by safeguarded Newton steps on the exact
# expansion.

GRID = 24          # points per bracketing scan
NEWTON = 40        # Newton steps per event, at most
MAX_LOBES = 10 ** 6  # deceleration maxima visited for the peak, at most
N_METRICS = 7      # rows of the output, in sweep's _METRICS order


@njit(**_JIT)
def _value(c, p, K, t):
    """Re sum_k c_k exp(p_k t)."""
    s = 0.0
    for k in range(K):
        s += (c[k] * np.exp(p[k] * t)).real
    return s


@njit(**_JIT)
def _crossing(c, c1, c2, p, K, t0, h, rising, limit, h_max, w, w1, z):
    """Bracket (lo, hi) of the first sign change of f = Re sum c exp(p t) after t0.

    c1 = c p and c2 = c p^2 are the coefficients of f' and f''. Scans GRID
    points of spacing h; between two points of one sign, an extremum (f'
    changing sign) that reaches the other sign is located by Newton on f',
    so a brief excursion across zero is not stepped over. Without a sign
    change the next stretch follows with the spacing quadrupled (at most
    h_max), until `limit`. (NaN, NaN) when none is found.
    """
    start, step = t0, h
    while True:
        for k in range(K):
            e = np.exp(p[k] * start)
            w[k] = c[k] * e
            w1[k] = c1[k] * e
            z[k] = np.exp(p[k] * step)
        prev = 0.0
        dprev = 0.0
        for k in range(K):
            prev += w[k].real
            dprev += w1[k].real
        for j in range(1, GRID):
            cur = 0.0
            dcur = 0.0
            for k in range(K):
                w[k] = w[k] * z[k]
                w1[k] = w1[k] * z[k]
                cur += w[k].real
                dcur += w1[k].real
            lo = start + (j - 1) * step
            if (prev < 0.0 and cur >= 0.0) if rising else (prev > 0.0 and cur <= 0.0):
                return lo, lo + step
            toward = (prev < 0.0 and dprev > 0.0 and dcur < 0.0) if rising else \
                (prev > 0.0 and dprev < 0.0 and dcur > 0.0)
            if toward:
                te = _newton(c1, c2, p, K, lo, lo + step)
                if np.isfinite(te):
                    fe = _value(c, p, K, te)
                    if (fe >= 0.0) if rising else (fe <= 0.0):
                        return lo, te
            prev, dprev = cur, dcur
        start += (GRID - 1) * step
        step = min(step * 4.0, h_max)
        if not start < limit:
            return np.nan, np.nan


@njit(**_JIT)
def _newton(c, c1, p, K, lo, hi):
    """Zero of Re sum c exp(p t) in [lo, hi] (c1 = c p: its derivative), safeguarded Newton.

    Started from the secant through the bracket's ends; stops when a step is
    below 1e-14 of t or the value is within the rounding of the sum at t.
    NaN when [lo, hi] holds no sign change.
    """
    f_lo = _value(c, p, K, lo)
    f_hi = _value(c, p, K, hi)
    if not ((np.sign(f_lo) != np.sign(f_hi)) or f_lo == 0.0 or f_hi == 0.0):
        return np.nan
    t = lo - f_lo * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
    if not (lo < t < hi):
        t = 0.5 * (lo + hi)
    for _ in range(NEWTON):
        f = 0.0
        df = 0.0
        size = 0.0
        for k in range(K):
            e = np.exp(p[k] * t)
            f += (c[k] * e).real
            df += (c1[k] * e).real
            size += abs(c[k] * e)
        if np.sign(f) == np.sign(f_lo):
            lo, f_lo = t, f
        else:
            hi = t
        # below the sum's rounding at t Newton only dithers
        if abs(f) <= 64 * _EPS * size:
            return t
        new = t - f / df
        if not (np.isfinite(new) and lo < new < hi):
            new = 0.5 * (lo + hi)
        moved = abs(new - t) > 1e-14 * abs(t)
        wide = hi - lo > 1e-14 * abs(t)
        t = new
        if not (moved and wide):
            break
    return t


@njit(**_JIT)
def _design(R, p, K, v0, out, i, c, w, w1, z):
    """The metrics of one design (R, p: its K expansion terms) into out[:, i].

    c (6, >= K) receives the coefficients of the derivatives; w, w1, z are
    work arrays of the scans.
    """
    for k in range(K):
        c[0, k] = R[k]
        for o in range(1, 6):
            c[o, k] = c[o - 1, k] * p[k]
    for r in range(N_METRICS):
        out[r, i] = np.nan
    if K == 0:
        return  # a design whose polynomials overflowed
    nonzero = np.inf
    log_sum = 0.0
    n_live = 0
    max_im = 0.0
    for k in range(K):
        mod = abs(p[k])
        # an exact zero pole (a permanent set) never decays; any other counts
        if mod > 0.0:
            nonzero = min(nonzero, mod)
            log_sum += np.log(mod)
            n_live += 1
        max_im = max(max_im, abs(p[k].imag))
    # the first scan spans one period at the geometric mean of the poles' moduli,
    # but never coarser than a sixth of the fastest oscillation's period, so
    # the first event of an oscillating response is not stepped over
    typical = np.exp(log_sum / n_live)
    h_osc = np.pi / (3 * max(max_im, 1e-300))
    h = min((2 * np.pi / typical) / (GRID - 1), h_osc)
    limit = 60.0 / nonzero

    lo, hi = _crossing(c[1], c[2], c[3], p, K, 0.0, h, False, limit, h_osc, w, w1, z)
    if not np.isfinite(lo):
        return
    t_m = _newton(c[1], c[2], p, K, lo, hi)
    out[1, i] = t_m
    out[0, i] = _value(c[0], p, K, t_m)
    if not np.isfinite(t_m):
        return
    lo, hi = _crossing(c[2], c[3], c[4], p, K, t_m, h, True, t_m + limit, h_osc, w, w1, z)
    if not np.isfinite(lo):
        return
    t_s = _newton(c[2], c[3], p, K, lo, hi)
    if not np.isfinite(t_s):
        return
    v_r = _value(c[1], p, K, t_s)
    out[2, i] = t_s
    out[3, i] = v_r
    out[4, i] = abs(v_r) / v0
    # peak deceleration of the contact phase: at impact or at a local maximum
    # (jerk rising through zero) before separation; every maximum is visited
    # (an oscillation has one a period, so the budget counts the periods)
    best_t = 0.0
    best_a = _value(c[2], p, K, 0.0)
    start = 0.0
    hp = min(h, t_s / (GRID - 1))
    lobes = 16 + int(min(2 * t_s * max_im / (2 * np.pi), MAX_LOBES))
    for lobe in range(lobes):
        # the first maximum on the fine grid (a fast mode's early peak is short);
        # after it, one stretch to the separation unless an oscillation asks for finer steps
        step = hp if lobe == 0 else min(h_osc, max((t_s - start) / (GRID - 1), hp))
        lo, hi = _crossing(c[3], c[4], c[5], p, K, start, step, True, t_s, h_osc, w, w1, z)
        if not (np.isfinite(lo) and lo < t_s):
            break
        hi = min(hi, t_s)
        tz = _newton(c[3], c[4], p, K, lo, hi)
        if not np.isfinite(tz):
            break
        az = _value(c[2], p, K, tz)
        if az < best_a:
            best_t, best_a = tz, az
        start = hi
    else:
        return  # the budget ran out before separation: no peak claimed
    out[5, i] = -best_a
    out[6, i] = best_t


@njit(**_JIT)
def residue_expansion(num, den, v0, R, p, K, repeated):
    """Residues R (S, n) and poles p (S, n) of v0 N/D per row.

    The first K[s] columns hold one pole of each conjugate pair (with twice
    its residue) and each real pole; K = 0 where a coefficient is not
    finite. `repeated` marks rows whose expansion cancels too much to be
    trusted to 1e-8: its terms' initial velocities sum |R_k p_k| exceed 1e7
    times the impact speed they add up to (poles within about 1e-7 of each
    other, or a looser cluster of three), or two poles coincide.
    """
    S = den.shape[0]
    n = den.shape[1] - 1
    roots = np.empty(n, np.complex128)
    for s in range(S):
        if not (_finite(num[s]) and _finite(den[s]) and np.isfinite(v0[s])):
            K[s] = 0
            repeated[s] = False
            continue
        monic_roots(den[s], roots)
        coincide = False
        size = 0.0
        k = 0
        for i in range(n):
            if roots[i].imag < 0:
                continue
            prod = 1.0 + 0j
            for j in range(n):
                if j != i:
                    prod *= roots[i] - roots[j]
            nval, _, _ = horner(num[s], roots[i])
            if prod != 0:
                R[s, k] = (2.0 if roots[i].imag > 0 else 1.0) * v0[s] * nval / prod
                size += abs(R[s, k] * roots[i])
            else:
                R[s, k] = complex(np.nan, np.nan)
                coincide = True
            p[s, k] = roots[i]
            k += 1
        K[s] = k
        repeated[s] = coincide or not size <= 1e7 * abs(v0[s])


@njit(**_JIT)
def event_metrics(R, p, K, v0, out):
    """Metrics of designs i (R[i, :K[i]], p[i, :K[i]], impact speed v0[i]) into out[:, i].

    Rows: max crush, its time, separation time, rebound velocity,
    restitution, peak deceleration, its time (NaN where an event does not occur).
    """
    n = R.shape[1]
    c = np.empty((6, n), np.complex128)
    w = np.empty(n, np.complex128)
    w1 = np.empty(n, np.complex128)
    z = np.empty(n, np.complex128)
    for i in range(R.shape[0]):
        _design(R[i], p[i], K[i], v0[i], out, i, c, w, w1, z)


# ---------------------------------------------------------------------------
# responses with their parameter Jacobian, Levenberg-Marquardt steps (crashctl.fitting)
#
# A model's crush per unit impact speed is ``x(s) = N(s) / D(s)`` with monic
# D of distinct roots p_k, so ``x(t) = sum_k N(p_k) / D'(p_k) exp(p_k t)`` and
# its derivatives of order o carry a factor p_k^o. With Q = N_j D - N D_j
# (the subscript j a derivative with respect to parameter j), differentiating
# the pole and the residue gives
#
#     dx^(o)/dtheta_j = sum_k (a_jok t + b_jok) exp(p_k t),
#     a = p^o Q(p) / D'(p)^2,
#     b = (o p^(o-1) Q(p) + p^o Q'(p)) / D'(p)^2 - p^o Q(p) D''(p) / D'(p)^3.

_ANCHOR = 64  # samples between exact exponentials on a uniform grid


@njit(**_JIT)
def _scratch(n, P, O, T):
    return (np.empty((O, n), np.complex128), np.empty((P, O, n), np.complex128),
            np.empty((P, O, n), np.complex128), np.empty(T), np.empty(T), np.empty(_ANCHOR),
            np.empty(_ANCHOR), np.empty(n, np.complex128))


@njit(**_JIT)
def _set_response(num, den, dnum, dden, t, dt, orders, max_cancellation, Y, J, slot, scratch):
    """Y[slot], J[slot] of one parameter set (see `fit_normal`); returns its status."""
    ycoef, acoef, bcoef, er, ei, zr, zi, p = scratch
    n = den.size - 1
    P = dnum.shape[0]
    O = orders.size
    T = t.size
    if not (_finite(num) and _finite(den) and _finite2(dnum) and _finite2(dden)):
        return 2
    monic_roots(den, p)
    top = 0
    for o in orders:
        top = max(top, o)
    size = 0.0
    for k in range(n):
        pk = p[k]
        D, D1, D2 = horner(den, pk)
        if D1 == 0:
            return 1
        Nv, N1, _ = horner(num, pk)
        inv = 1.0 / D1
        size += abs(Nv * inv * pk)
        po = 1.0 + 0j
        for o in range(top + 1):
            for oi in range(O):
                if orders[oi] == o:
                    ycoef[oi, k] = po * Nv * inv
            po *= pk
        for j in range(P):
            Nj, Nj1, _ = horner(dnum[j], pk)
            Dj, Dj1, _ = horner(dden[j], pk)
            q = Nj * D - Nv * Dj
            dq = Nj1 * D + Nj * D1 - N1 * Dj - Nv * Dj1
            for oi in range(O):
                o = orders[oi]
                po = pk ** o
                dpo = o * pk ** (o - 1) if o > 0 else 0.0 + 0j
                acoef[j, oi, k] = po * q * inv * inv
                bcoef[j, oi, k] = (dpo * q + po * dq) * inv * inv - po * q * D2 * inv * inv * inv
    # nearly repeated poles: the terms' initial velocities cancel (and the
    # Jacobian's, by the square of it); leave the set to the state-space kernel.
    # They add up to x'(0), the coefficient of s^(n-2) of N (N/D ~ x'(0)/s^2),
    # known exactly, while their computed sum may be rounding noise itself
    initial = abs(num[num.size - n + 1]) if num.size >= n - 1 else 0.0
    if not size <= max_cancellation * initial:
        return 1
    for oi in range(O):
        for i in range(T):
            Y[slot, oi, i] = 0.0
        for j in range(P):
            for i in range(T):
                J[slot, j, oi, i] = 0.0
    for k in range(n):
        # the roots are exactly real or exactly conjugate: one pole of each
        # pair, doubled, and the real part of the sum
        if p[k].imag < 0:
            continue
        pk = p[k]
        w = 2.0 if pk.imag > 0 else 1.0
        if dt > 0:
            # exp(p t) = exp(p t_b) z^j within blocks of _ANCHOR samples;
            # the powers z^j once, so the products are independent
            z = np.exp(pk * dt)
            zr[0], zi[0] = 1.0, 0.0
            zj = 1.0 + 0j
            for j in range(1, min(_ANCHOR, T)):
                zj *= z
                zr[j], zi[j] = zj.real, zj.imag
            for b0 in range(0, T, _ANCHOR):
                e = w * np.exp(pk * t[b0])
                for j in range(min(_ANCHOR, T - b0)):
                    er[b0 + j] = e.real * zr[j] - e.imag * zi[j]
                    ei[b0 + j] = e.real * zi[j] + e.imag * zr[j]
        else:
            for i in range(T):
                e = w * np.exp(pk * t[i])
                er[i] = e.real
                ei[i] = e.imag
        # one contiguous pass per output row (vectorisable)
        for oi in range(O):
            c = ycoef[oi, k]
            row = Y[slot, oi]
            for i in range(T):
                row[i] += c.real * er[i] - c.imag * ei[i]
            for j in range(P):
                a = acoef[j, oi, k]
                b = bcoef[j, oi, k]
                row = J[slot, j, oi]
                for i in range(T):
                    row[i] += (a.real * t[i] + b.real) * er[i] - (a.imag * t[i] + b.imag) * ei[i]
    return 0


@njit(**_JIT)
def fit_normal(num, den, dnum, dden, t, dt, orders, max_cancellation, gain, target, A, g, cost,
               status, Y, J, store):
    """Signals, Jacobian and normal equations of the residuals r = gain Y - target.

    For each parameter set s: num (S, a), den (S, n+1) monic, dnum (S, P, a),
    dden (S, P, n+1) their derivatives. The signals Y[s, o] = x^(orders[o])(t)
    (per unit v0) and their Jacobian J[s, j, o] go to Y, J (S, O, T),
    (S, P, O, T) when `store`; otherwise Y, J hold one set (1, ...) and are
    overwritten set by set. gain (O,) and target (O, T) weight each signal;
    A (S, P, P) = J_r^T J_r, g (S, P) = J_r^T r, cost (S,) = r.r. dt > 0
    marks a uniform grid (powers of exp(p dt), exact exponentials every
    _ANCHOR samples). Status 1: the poles nearly repeat (the terms of the
    residue expansion cancel: the sum of their initial velocities' moduli
    exceeds max_cancellation times their sum); status 2: a coefficient is
    not finite; for both Y, J, A and g are not set and the cost is inf.
    """
    S, P = dnum.shape[0], dnum.shape[1]
    O = orders.size
    T = t.size
    r = np.empty((O, T))
    scratch = _scratch(den.shape[1] - 1, P, O, T)
    for s in range(S):
        slot = s if store else 0
        status[s] = _set_response(num[s], den[s], dnum[s], dden[s], t, dt, orders,
                                  max_cancellation, Y, J, slot, scratch)
        if status[s] != 0:
            cost[s] = np.inf
            continue
        c = 0.0
        for o in range(O):
            for i in range(T):
                r[o, i] = gain[o] * Y[slot, o, i] - target[o, i]
                c += r[o, i] * r[o, i]
        cost[s] = c if np.isfinite(c) else np.inf
        for p in range(P):
            acc = 0.0
            for o in range(O):
                part = 0.0
                for i in range(T):
                    part += J[slot, p, o, i] * r[o, i]
                acc += gain[o] * part
            g[s, p] = acc
            for q in range(p + 1):
                acc = 0.0
                for o in range(O):
                    part = 0.0
                    for i in range(T):
                        part += J[slot, p, o, i] * J[slot, q, o, i]
                    acc += gain[o] * gain[o] * part
                A[s, p, q] = acc
                A[s, q, p] = acc


@njit(**_JIT)
def _solve(M, b):
    """x with M x = b (Gaussian elimination, partial pivoting); NaN if M is singular."""
    P = b.size
    M = M.copy()
    x = b.copy()
    for k in range(P):
        piv = k
        for i in range(k + 1, P):
            if abs(M[i, k]) > abs(M[piv, k]):
                piv = i
        if M[piv, k] == 0.0 or not np.isfinite(M[piv, k]):
            for i in range(P):
                x[i] = np.nan
            return x
        if piv != k:
            for j in range(P):
                M[k, j], M[piv, j] = M[piv, j], M[k, j]
            x[k], x[piv] = x[piv], x[k]
        for i in range(k + 1, P):
            f = M[i, k] / M[k, k]
            for j in range(k, P):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for k in range(P - 1, -1, -1):
        acc = x[k]
        for j in range(k + 1, P):
            acc -= M[k, j] * x[j]
        x[k] = acc / M[k, k]
    return x


@njit(**_JIT)
def propose(theta, A, g, lam, lower, upper, idx):
    """Marquardt steps of the sets idx: trial points (len(idx), P) and predicted reductions.

    The damping scales the diagonal of J J^T (floored at 1e-12 of its
    largest entry); a singular system falls back to a scaled gradient step;
    the trial is clipped to the bounds.
    """
    P = theta.shape[1]
    trial = np.empty((idx.size, P))
    predicted = np.empty(idx.size)
    M = np.empty((P, P))
    diag = np.empty(P)
    for q in range(idx.size):
        s = idx[q]
        top = 0.0
        for p in range(P):
            top = max(top, A[s, p, p])
        for p in range(P):
            diag[p] = max(A[s, p, p], 1e-12 * top + 1e-300)
            for j in range(P):
                M[p, j] = A[s, p, j]
            M[p, p] += lam[s] * diag[p]
        delta = _solve(M, -g[s])
        if not np.isfinite(delta).all():
            for p in range(P):
                delta[p] = -g[s, p] / diag[p] / (1 + lam[s])
        for p in range(P):
            d = delta[p] if np.isfinite(delta[p]) else 0.0
            trial[q, p] = min(max(theta[s, p] + d, lower[p]), upper[p])
        red = 0.0
        for p in range(P):
            step_p = trial[q, p] - theta[s, p]
            red += 2 * g[s, p] * step_p
            for j in range(P):
                red += step_p * A[s, p, j] * (trial[q, j] - theta[s, j])
        predicted[q] = -red
    return trial, predicted


@njit(**_JIT)
def accept(idx, trial, predicted, c_new, A_new, g_new, theta, cost, A, g, lam, nu, active, tol):
    """Take the trials that lower the cost, update the damping (Nielsen's rule); in place.

    A set stops when an accepted step gains less than `tol` of its cost,
    when its damping exceeds 1e12 without progress, or when it no longer moves.
    """
    P = theta.shape[1]
    for q in range(idx.size):
        s = idx[q]
        moved = 0.0
        for p in range(P):
            moved = max(moved, abs(trial[q, p] - theta[s, p]))
        if np.isfinite(c_new[q]) and c_new[q] < cost[s] and moved > 0:
            # a clipped step can have a non-positive predicted reduction: no
            # evidence that the model is good, so the damping is not relaxed
            rho = (cost[s] - c_new[q]) / predicted[q] if predicted[q] > 0 else 0.0
            gain = (cost[s] - c_new[q]) / max(cost[s], 1e-300)
            # element loops: slice assignments are slow to compile
            for p in range(P):
                theta[s, p] = trial[q, p]
                g[s, p] = g_new[q, p]
                for j in range(P):
                    A[s, p, j] = A_new[q, p, j]
            cost[s] = c_new[q]
            lam[s] = max(lam[s] * max(1.0 / 3.0, 1 - (2 * min(max(rho, 0.0), 1.0) - 1) ** 3), 1e-15)
            nu[s] = 2.0
            done = gain < tol
        else:
            lam[s] *= nu[s]
            nu[s] *= 2.0
            done = lam[s] > 1e12
        if done or moved < 1e-10:
            active[s] = False


# ---------------------------------------------------------------------------
# the same kernels, interpreted
#
# A single design's event search takes well under a millisecond interpreted,
# while compiling it takes seconds; so one response's metrics run the
# kernels' own Python source (the same operations in the same order, hence
# the same numbers), and only the bulk work of sweeps and fits, where
# compiled code pays, is compiled. A first `crashctl fit` so compiles only
# what the fit itself needs.

_INTERPRETED = {}


def interpreted(name):
    """The kernel `name` as plain Python: its source, calling its callees' sources.

    Parameters
    ----------
    name : str
        A kernel of this module (``"event_metrics"``, ``"_newton"``, ...).

    Returns
    -------
    function

    Examples
    --------
    >>> import numpy as np
    >>> c = np.array([-1j]); p = np.array([1j])          # x(t) = sin t
    >>> t = interpreted("_newton")(c * p, c * p * p, p, 1, 1.0, 2.0)
    >>> bool(abs(t - np.pi / 2) < 1e-14)
    True
    """
    import types

    from numba.core.registry import CPUDispatcher

    if not _INTERPRETED:
        namespace = dict(globals())
        for key, obj in globals().items():
            if isinstance(obj, CPUDispatcher):
                f = obj.py_func
                namespace[key] = types.FunctionType(f.__code__, namespace, key, f.__defaults__,
                                                    f.__closure__)
        _INTERPRETED.update((k, v) for k, v in namespace.items()
                            if isinstance(globals().get(k), CPUDispatcher))
    try:
        return _INTERPRETED[name]
    except KeyError:
        raise KeyError(f"{name!r} is not a kernel of crashctl._kernels") from None


#: the kernels a fit compiles (and the kernels they call): the ones whose
#: compilation a first command waits for
FIT_KERNELS = ("fit_normal", "propose", "accept")


def uncompiled(names=FIT_KERNELS):
    """How many of the kernels `names` have neither code in this process nor a cache entry.

    Returns 0 where numba's cache cannot be inspected (it is then not guessed).
    """
    from numba.core.registry import CPUDispatcher

    cold = 0
    for name in names:
        obj = globals()[name]
        if not isinstance(obj, CPUDispatcher) or obj.overloads:
            continue
        try:
            index = obj._cache._cache_file._load_index()
        except AttributeError:
            return 0
        except Exception:  # an index numba cannot read is one it compiles anew
            index = None
        cold += not index
    return cold
