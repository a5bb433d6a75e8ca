"""An adaptive Dormand-Prince 8(5,3) integrator (DOP853) with dense output and event
location, in plain Python floats: no NumPy, no SciPy.

Why not ``scipy.integrate.solve_ivp``: importing it costs ~0.4 s (it pulls
scipy.optimize, scipy.special and scipy.sparse), and the threshold search
(:mod:`valvectl.sim.threshold`) integrates a 2-dimensional system a few dozen times, for
which per-step NumPy overhead dominates anyway. This module is the same method as
``solve_ivp(method="DOP853", events=...)``, step for step:

- the Butcher tableau, the 5th/3rd-order error estimators and the 7th-order dense
  output of Hairer, Norsett & Wanner (Solving ODEs I, Sec. II.10; the ``dop853.f``
  coefficients, as tabulated by SciPy),
- the same step-size control (error norm ``|h| e5^2 / sqrt(n (e5^2 + 0.01 e3^2))`` with
  ``scale = atol + rtol max(|y|, |y_new|)``, safety 0.9, factor limits 0.2 and 10, no
  growth right after a rejection, the minimum step ``10 ulp(t)``), the same initial step
  (Hairer's algorithm), the same event semantics (a sign change from ``g <= 0`` to
  ``g >= 0`` is "up", the reverse "down"; the root on the dense output by Brent's method
  to ``4 eps``; the earliest terminal event ends the run).

So it takes the same steps as SciPy up to rounding (the stage sums are added in another
order); tests/test_sim_ode.py checks it against closed forms and against ``solve_ivp``.
The system is small (``n`` of a few): states are tuples of floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from valvectl.numerics import brentq

# ---------------------------------------------------------------- the DOP853 tableau
_C = (
    0.0,
    0.526001519587677318785587544488e-01,
    0.789002279381515978178381316732e-01,
    0.118350341907227396726757197510,
    0.281649658092772603273242802490,
    0.333333333333333333333333333333,
    0.25,
    0.307692307692307692307692307692,
    0.651282051282051282051282051282,
    0.6,
    0.857142857142857142857142857142,
    1.0,
    1.0,
    0.1,
    0.2,
    0.777777777777777777777777777778,
)

# rows of A as (column, coefficient) pairs, zeros omitted; row 12 is B (the 8th order
# solution); rows 13-15 are the extra stages of the dense output
_A = (
    (),
    ((0, 5.26001519587677318785587544488e-2),),
    ((0, 1.97250569845378994544595329183e-2), (1, 5.91751709536136983633785987549e-2)),
    ((0, 2.95875854768068491816892993775e-2), (2, 8.87627564304205475450678981324e-2)),
    (
        (0, 2.41365134159266685502369798665e-1),
        (2, -8.84549479328286085344864962717e-1),
        (3, 9.24834003261792003115737966543e-1),
    ),
    (
        (0, 3.7037037037037037037037037037e-2),
        (3, 1.70828608729473871279604482173e-1),
        (4, 1.25467687566822425016691814123e-1),
    ),
    (
        (0, 3.7109375e-2),
        (3, 1.70252211019544039314978060272e-1),
        (4, 6.02165389804559606850219397283e-2),
        (5, -1.7578125e-2),
    ),
    (
        (0, 3.70920001185047927108779319836e-2),
        (3, 1.70383925712239993810214054705e-1),
        (4, 1.07262030446373284651809199168e-1),
        (5, -1.53194377486244017527936158236e-2),
        (6, 8.27378916381402288758473766002e-3),
    ),
    (
        (0, 6.24110958716075717114429577812e-1),
        (3, -3.36089262944694129406857109825),
        (4, -8.68219346841726006818189891453e-1),
        (5, 2.75920996994467083049415600797e1),
        (6, 2.01540675504778934086186788979e1),
        (7, -4.34898841810699588477366255144e1),
    ),
    (
        (0, 4.77662536438264365890433908527e-1),
        (3, -2.48811461997166764192642586468),
        (4, -5.90290826836842996371446475743e-1),
        (5, 2.12300514481811942347288949897e1),
        (6, 1.52792336328824235832596922938e1),
        (7, -3.32882109689848629194453265587e1),
        (8, -2.03312017085086261358222928593e-2),
    ),
    (
        (0, -9.3714243008598732571704021658e-1),
        (3, 5.18637242884406370830023853209),
        (4, 1.09143734899672957818500254654),
        (5, -8.14978701074692612513997267357),
        (6, -1.85200656599969598641566180701e1),
        (7, 2.27394870993505042818970056734e1),
        (8, 2.49360555267965238987089396762),
        (9, -3.0467644718982195003823669022),
    ),
    (
        (0, 2.27331014751653820792359768449),
        (3, -1.05344954667372501984066689879e1),
        (4, -2.00087205822486249909675718444),
        (5, -1.79589318631187989172765950534e1),
        (6, 2.79488845294199600508499808837e1),
        (7, -2.85899827713502369474065508674),
        (8, -8.87285693353062954433549289258),
        (9, 1.23605671757943030647266201528e1),
        (10, 6.43392746015763530355970484046e-1),
    ),
    (
        (0, 5.42937341165687622380535766363e-2),
        (5, 4.45031289275240888144113950566),
        (6, 1.89151789931450038304281599044),
        (7, -5.8012039600105847814672114227),
        (8, 3.1116436695781989440891606237e-1),
        (9, -1.52160949662516078556178806805e-1),
        (10, 2.01365400804030348374776537501e-1),
        (11, 4.47106157277725905176885569043e-2),
    ),
    (
        (0, 5.61675022830479523392909219681e-2),
        (6, 2.53500210216624811088794765333e-1),
        (7, -2.46239037470802489917441475441e-1),
        (8, -1.24191423263816360469010140626e-1),
        (9, 1.5329179827876569731206322685e-1),
        (10, 8.20105229563468988491666602057e-3),
        (11, 7.56789766054569976138603589584e-3),
        (12, -8.298e-3),
    ),
    (
        (0, 3.18346481635021405060768473261e-2),
        (5, 2.83009096723667755288322961402e-2),
        (6, 5.35419883074385676223797384372e-2),
        (7, -5.49237485713909884646569340306e-2),
        (10, -1.08347328697249322858509316994e-4),
        (11, 3.82571090835658412954920192323e-4),
        (12, -3.40465008687404560802977114492e-4),
        (13, 1.41312443674632500278074618366e-1),
    ),
    (
        (0, -4.28896301583791923408573538692e-1),
        (5, -4.69762141536116384314449447206),
        (6, 7.68342119606259904184240953878),
        (7, 4.06898981839711007970213554331),
        (8, 3.56727187455281109270669543021e-1),
        (12, -1.39902416515901462129418009734e-3),
        (13, 2.9475147891527723389556272149),
        (14, -9.15095847217987001081870187138),
    ),
)
_B = _A[12]
_N_STAGES = 12

# error estimators over the 13 stages (stage 12 = f at the new point)
_E5 = (
    (0, 0.1312004499419488073250102996e-1),
    (5, -0.1225156446376204440720569753e1),
    (6, -0.4957589496572501915214079952),
    (7, 0.1664377182454986536961530415e1),
    (8, -0.3503288487499736816886487290),
    (9, 0.3341791187130174790297318841),
    (10, 0.8192320648511571246570742613e-1),
    (11, -0.2235530786388629525884427845e-1),
)
_E3 = tuple(
    (
        j,
        b
        - {
            0: 0.244094488188976377952755905512,
            8: 0.733846688281611857341361741547,
            11: 0.220588235294117647058823529412e-1,
        }.get(j, 0.0),
    )
    for j, b in _B
) + ((12, 0.0),)

# dense output: rows 3..6 of the interpolant's coefficients over the 16 stages
_D = (
    (
        (0, -0.84289382761090128651353491142e1),
        (5, 0.56671495351937776962531783590),
        (6, -0.30689499459498916912797304727e1),
        (7, 0.23846676565120698287728149680e1),
        (8, 0.21170345824450282767155149946e1),
        (9, -0.87139158377797299206789907490),
        (10, 0.22404374302607882758541771650e1),
        (11, 0.63157877876946881815570249290),
        (12, -0.88990336451333310820698117400e-1),
        (13, 0.18148505520854727256656404962e2),
        (14, -0.91946323924783554000451984436e1),
        (15, -0.44360363875948939664310572000e1),
    ),
    (
        (0, 0.10427508642579134603413151009e2),
        (5, 0.24228349177525818288430175319e3),
        (6, 0.16520045171727028198505394887e3),
        (7, -0.37454675472269020279518312152e3),
        (8, -0.22113666853125306036270938578e2),
        (9, 0.77334326684722638389603898808e1),
        (10, -0.30674084731089398182061213626e2),
        (11, -0.93321305264302278729567221706e1),
        (12, 0.15697238121770843886131091075e2),
        (13, -0.31139403219565177677282850411e2),
        (14, -0.93529243588444783865713862664e1),
        (15, 0.35816841486394083752465898540e2),
    ),
    (
        (0, 0.19985053242002433820987653617e2),
        (5, -0.38703730874935176555105901742e3),
        (6, -0.18917813819516756882830838328e3),
        (7, 0.52780815920542364900561016686e3),
        (8, -0.11573902539959630126141871134e2),
        (9, 0.68812326946963000169666922661e1),
        (10, -0.10006050966910838403183860980e1),
        (11, 0.77771377980534432092869265740),
        (12, -0.27782057523535084065932004339e1),
        (13, -0.60196695231264120758267380846e2),
        (14, 0.84320405506677161018159903784e2),
        (15, 0.11992291136182789328035130030e2),
    ),
    (
        (0, -0.25693933462703749003312586129e2),
        (5, -0.15418974869023643374053993627e3),
        (6, -0.23152937917604549567536039109e3),
        (7, 0.35763911791061412378285349910e3),
        (8, 0.93405324183624310003907691704e2),
        (9, -0.37458323136451633156875139351e2),
        (10, 0.10409964950896230045147246184e3),
        (11, 0.29840293426660503123344363579e2),
        (12, -0.43533456590011143754432175058e2),
        (13, 0.96324553959188282948394950600e2),
        (14, -0.39177261675615439165231486172e2),
        (15, -0.14972683625798562581422125276e3),
    ),
)

_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERR_EXPONENT = -1.0 / 8.0  # error estimator of order 7
_EPS = 2.220446049250313e-16

State = tuple[float, ...]
Rhs = Callable[[float, State], Sequence[float]]


@dataclass(frozen=True)
class Event:
    """``g(t, y) = 0`` crossed in ``direction`` (+1 up, -1 down, 0 either); a terminal
    event ends the integration."""

    g: Callable[[float, State], float]
    direction: int = 0
    terminal: bool = True


@dataclass(frozen=True)
class Result:
    """Where the integration ended: ``event`` is the index of the terminal event that
    ended it (``None``: reached ``t_bound``), at ``t`` in state ``y``; ``nfev`` right-hand
    side evaluations, ``nsteps`` accepted steps; ``events`` every located event as
    ``(index, t, y)`` in time order (non-terminal ones included)."""

    event: int | None
    t: float
    y: State
    nfev: int
    nsteps: int
    events: tuple[tuple[int, float, State], ...]


def _comb(K, row, n):
    """``sum_j a_j K[j]`` for one sparse row of coefficients (a tuple per component)."""
    return [sum(a * K[j][i] for j, a in row) for i in range(n)]


def _rms(v: Sequence[float]) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v))


def _initial_step(
    f: Rhs, t0: float, y0: State, f0: Sequence[float], t_bound: float, rtol: float, atol: float
) -> float:
    """Hairer, Norsett & Wanner's starting step (as in SciPy's ``select_initial_step``)."""
    length = abs(t_bound - t0)
    if length == 0.0:
        return 0.0
    scale = [atol + abs(v) * rtol for v in y0]
    d0 = _rms([v / s for v, s in zip(y0, scale, strict=True)])
    d1 = _rms([v / s for v, s in zip(f0, scale, strict=True)])
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, length)
    y1 = tuple(v + h0 * d for v, d in zip(y0, f0, strict=True))
    f1 = f(t0 + h0, y1)
    d2 = _rms([(a - b) / s for a, b, s in zip(f1, f0, scale, strict=True)]) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, length)


class _Dense:
    """The 7th-order dense output on one accepted step ``[t_old, t_old + h]``."""

    __slots__ = ("t_old", "h", "y_old", "F")

    def __init__(self, f: Rhs, t_old, h, y_old, y_new, f_old, f_new, K, n):
        for s in range(13, 16):
            dy = _comb(K, _A[s], n)
            K[s] = f(t_old + _C[s] * h, tuple(v + h * d for v, d in zip(y_old, dy, strict=True)))
        delta = [b - a for a, b in zip(y_old, y_new, strict=True)]
        F = [
            delta,
            [h * fo - d for fo, d in zip(f_old, delta, strict=True)],
            [2.0 * d - h * (fn + fo) for d, fn, fo in zip(delta, f_new, f_old, strict=True)],
        ]
        F += [[h * v for v in _comb(K, row, n)] for row in _D]
        self.t_old, self.h, self.y_old, self.F = t_old, h, y_old, F

    def __call__(self, t: float) -> State:
        x = (t - self.t_old) / self.h
        n = len(self.y_old)
        y = [0.0] * n
        for i, row in enumerate(reversed(self.F)):
            w = x if i % 2 == 0 else 1.0 - x
            y = [(a + b) * w for a, b in zip(y, row, strict=True)]
        return tuple(a + b for a, b in zip(y, self.y_old, strict=True))


def dop853(
    f: Rhs,
    t0: float,
    y0: Sequence[float],
    t_bound: float,
    *,
    rtol: float = 1e-12,
    atol: float = 1e-14,
    events: Sequence[Event] = (),
    max_steps: int = 10_000_000,
) -> Result:
    """Integrate ``y' = f(t, y)`` from ``(t0, y0)`` towards ``t_bound > t0`` with DOP853,
    stopping at the first terminal event.

    ``f`` returns a sequence of floats (length ``n``). Raises ``RuntimeError`` if the
    step falls below ``10 ulp(t)`` (as SciPy's "required step size is less than spacing
    between numbers") or after ``max_steps`` accepted steps.
    """
    if not t_bound > t0:
        raise ValueError(f"t_bound = {t_bound} must be above t0 = {t0}")
    if not (rtol > 0 and atol >= 0):
        raise ValueError(f"rtol = {rtol} must be > 0 and atol = {atol} >= 0")
    n = len(y0)
    t = float(t0)
    y = tuple(float(v) for v in y0)
    fy = tuple(f(t, y))
    nfev = 1
    h_abs = _initial_step(f, t, y, fy, t_bound, rtol, atol)
    nfev += 1
    g_old = [ev.g(t, y) for ev in events]
    found: list[tuple[int, float, State]] = []
    K: list = [None] * 16
    nsteps = 0
    while t < t_bound:
        if nsteps >= max_steps:
            raise RuntimeError(f"no result after {max_steps} steps (t = {t:g})")
        min_step = 10.0 * abs(math.nextafter(t, math.inf) - t)
        h_abs = max(h_abs, min_step)
        rejected = False
        while True:
            if h_abs < min_step:
                raise RuntimeError(f"step size below the spacing of floats at t = {t:g}")
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            K[0] = fy
            for s in range(1, _N_STAGES):
                dy = _comb(K, _A[s], n)
                K[s] = f(t + _C[s] * h, tuple(v + h * d for v, d in zip(y, dy, strict=True)))
            dy = _comb(K, _B, n)
            y_new = tuple(v + h * d for v, d in zip(y, dy, strict=True))
            f_new = tuple(f(t_new, y_new))
            K[12] = f_new
            nfev += _N_STAGES
            scale = [atol + max(abs(a), abs(b)) * rtol for a, b in zip(y, y_new, strict=True)]
            e5 = [v / s for v, s in zip(_comb(K, _E5, n), scale, strict=True)]
            e3 = [v / s for v, s in zip(_comb(K, _E3, n), scale, strict=True)]
            n5 = sum(v * v for v in e5)
            n3 = sum(v * v for v in e3)
            if n5 == 0.0 and n3 == 0.0:
                err = 0.0
            else:
                err = h_abs * n5 / math.sqrt((n5 + 0.01 * n3) * n)
            if err < 1.0:
                factor = (
                    _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, _SAFETY * err**_ERR_EXPONENT)
                )
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(_MIN_FACTOR, _SAFETY * err**_ERR_EXPONENT)
            rejected = True
        nsteps += 1
        t_old, y_old, f_old = t, y, fy
        t, y, fy = t_new, y_new, f_new
        if events:
            g_new = [ev.g(t, y) for ev in events]
            active = []
            for i, ev in enumerate(events):
                a, b = g_old[i], g_new[i]
                up = a <= 0.0 <= b
                down = a >= 0.0 >= b
                if (
                    (up and ev.direction > 0)
                    or (down and ev.direction < 0)
                    or ((up or down) and ev.direction == 0)
                ):
                    active.append(i)
            g_old = g_new
            if active:
                sol = _Dense(f, t_old, h, y_old, y, f_old, fy, K, n)
                nfev += 3
                roots = []
                for i in active:
                    gi = events[i].g
                    roots.append(
                        (
                            brentq(
                                lambda s, gi=gi, sol=sol: gi(s, sol(s)),
                                t_old,
                                t,
                                xtol=4 * _EPS,
                                rtol=4 * _EPS,
                            ),
                            i,
                        )
                    )
                roots.sort()
                for r, i in roots:
                    found.append((i, r, sol(r)))
                    if events[i].terminal:
                        return Result(i, r, sol(r), nfev, nsteps, tuple(found))
    return Result(None, t, y, nfev, nsteps, tuple(found))
