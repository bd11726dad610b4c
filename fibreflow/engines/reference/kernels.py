"""The compiled loops of the reference engine: contact, wall and joint forces, neighbour lists
built from cells, and the half-step leap-frog integrator (kick, drift, kick) with each element's
rotation moved exactly as a free symmetric top between kicks.

Element i is the spherocylinder of radius r around the segment x_i -/+ h u_i. Vectors are
3-tuples inside the loops, so nothing is allocated per pair. Modes: 0 free, 1 held still, 2 turned
about its own axis at the parameter P_WDRIVE (rad/s). Stats, per call: 0 worst overlap / d,
1 worst joint opening / (d/2), 2 worst joint bend (rad), 3 worst joint twist (rad), 4 elastic
energy (J), 5 neighbour builds, 6 contacts.

Sleep: ``active`` is 0 for an element not in the simulation, 1 awake, 2 asleep (its fibre at rest:
kept where it is, not integrated, its floor and wall contacts and joints not evaluated, its
contacts with other sleepers skipped with their tangential history kept). A contact with an awake
element is evaluated as ever; a force on the sleeper that departs by more than P_WAKE from the one
that contact carried when both were last awake (a new contact: from none), or contact points moving
apart or together faster than P_WAKEV, flags it in ``wake``, and ``advance`` returns at the end of
that step for the driver to wake its fibre. A pair's history row holds its tangential spring
(columns 0-2) and that reference force on its first element (3-5): NH columns."""
from __future__ import annotations

import math
import types

import numpy as np
from numba import njit, prange

from ...geometry import closest_params
from .model import (P_CB, P_CJ, P_CTOR, P_CV, P_CW, P_DT, P_FLOOR, P_G, P_GN, P_GW, P_H, P_IAX, P_ITR, P_K,
                    P_KB, P_KJ, P_KT, P_KTOR, P_M, P_MU, P_MUW, P_R, P_SKIN, P_VR, P_WAKE, P_WAKEV, P_WDRIVE, P_WFIBRE,
                    P_WLIM)

N_STATS = 7
NH = 6  # columns of a pair's history: tangential spring, then the force of its last awake step


def _twins(loop):
    """(parallel, serial) compilations of one loop over prange: the parallel one runs on numba's
    threads, the serial one (prange read as range) costs no thread start-up, for one thread. The
    serial twin is a copy under its own name, so that the two do not share a cache entry."""
    serial = types.FunctionType(loop.__code__, loop.__globals__, loop.__name__ + "_ser", loop.__defaults__,
                                loop.__closure__)
    serial.__qualname__ = loop.__qualname__ + "_ser"
    return njit(cache=True, parallel=True)(loop), njit(cache=True)(serial)


@njit(cache=True)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True)
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True)
def _mul(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@njit(cache=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def _row(arr, i):
    return (arr[i, 0], arr[i, 1], arr[i, 2])


@njit(cache=True)
def _addto(arr, i, a):
    arr[i, 0] += a[0]
    arr[i, 1] += a[1]
    arr[i, 2] += a[2]


@njit(cache=True)
def _rotate(vec, k, c, s):
    """Rodrigues: vec turned about the unit axis k by the angle with cosine c and sine s."""
    kv = _cross(k, vec)
    kd = _dot(k, vec) * (1.0 - c)
    return (vec[0] * c + kv[0] * s + k[0] * kd, vec[1] * c + kv[1] * s + k[1] * kd,
            vec[2] * c + kv[2] * s + k[2] * kd)


@njit(cache=True)
def omega_of(L, u, i_ax, i_tr):
    """Angular velocity of a symmetric top: L / I_tr + (L.u) (1/I_ax - 1/I_tr) u."""
    lu = _dot(L, u) * (1.0 / i_ax - 1.0 / i_tr)
    return (L[0] / i_tr + lu * u[0], L[1] / i_tr + lu * u[1], L[2] / i_tr + lu * u[2])


@njit(cache=True)
def _tangential(n, vr, hist, kt, gamma, lim, dt):
    """History spring and dashpot in the tangent plane of n with a Coulomb limit lim: returns (force
    on the first body, new history)."""
    vn = _dot(vr, n)
    vt = _sub(vr, _mul(n, vn))
    # the history spring turned into the current tangent plane, its length kept
    old = math.sqrt(_dot(hist, hist))
    xi = _sub(hist, _mul(n, _dot(hist, n)))
    new = math.sqrt(_dot(xi, xi))
    if new > 0.0:
        xi = _mul(xi, old / new)
    xi = _add(xi, _mul(vt, dt))
    ft = (-kt * xi[0] - gamma * vt[0], -kt * xi[1] - gamma * vt[1], -kt * xi[2] - gamma * vt[2])
    ftm = math.sqrt(_dot(ft, ft))
    if ftm > lim:
        ft = _mul(ft, lim / ftm) if ftm > 0.0 else ft
        xi = _mul(_add(ft, _mul(vt, gamma)), -1.0 / kt)
    return ft, xi


@njit(cache=True)
def _spring_dashpot_slider(n, delta, vr, hist, k, kt, gamma, mu, dt):
    """Linear spring-dashpot normal force and history spring tangential force with a Coulomb
    limit (as LAMMPS's hooke + linear_history, tangential dashpot = normal): returns (force on
    the first body, new history, elastic energy)."""
    fn = k * delta - gamma * _dot(vr, n)
    ft, xi = _tangential(n, vr, hist, kt, gamma, mu * abs(fn), dt)
    f = _add(_mul(n, fn), ft)
    return f, xi, 0.5 * k * delta * delta + 0.5 * kt * _dot(xi, xi)


@njit(cache=True)
def _wall_contact(i, slot, p_end, n, delta, x, v, w, whist, F, T, prm, scale):
    """One end sphere against a wall, its stiffnesses and dashpots times scale (1/2 each for an
    element lying along the wall: one line contact, not two)."""
    r = prm[P_R]
    cp = _sub(p_end, _mul(n, r - 0.5 * delta))  # the middle of the overlap
    xi_ = _row(x, i)
    arm = _sub(cp, xi_)
    vr = _add(_row(v, i), _cross(_row(w, i), arm))
    hist = (whist[i, slot, 0], whist[i, slot, 1], whist[i, slot, 2])
    f, h, e = _spring_dashpot_slider(n, delta, vr, hist, prm[P_K] * scale, prm[P_KT] * scale, prm[P_GW] * scale,
                                     prm[P_MUW], prm[P_DT])
    whist[i, slot, 0], whist[i, slot, 1], whist[i, slot, 2] = h
    _addto(F, i, f)
    _addto(T, i, _cross(arm, f))
    return e


# Near-parallel pairs (docs/reference.md): the paper's closest points jump from one end of the overlap
# to the other as the small angle between two elements changes sign, so its potential has a V-shaped
# kink there and a settled pair can keep rocking. Below NP_LO (sine of the angle times L_e / d) the
# normal force is a line contact instead: springs of k/2 at the two ends of the overlap along the
# bisector, each an end point measured to the other segment; above NP_HI the paper's contact; in
# between the two potentials blend by a smoothstep in sin^2 of the angle, with the torque of the
# blend itself, so the force is the gradient of one continuous potential everywhere.
NP_LO, NP_HI = 0.05, 0.1


@njit(cache=True)
def near_parallel_weight(s2, h, d):
    """(w, dw/ds2) of the line contact for sin^2 s2 of the angle between elements of half-length h."""
    lo = NP_LO * d / (2.0 * h)
    hi = NP_HI * d / (2.0 * h)
    s_lo, s_hi = lo * lo, hi * hi
    if s2 >= s_hi:
        return 0.0, 0.0
    if s2 <= s_lo:
        return 1.0, 0.0
    t = (s2 - s_lo) / (s_hi - s_lo)
    return 1.0 - t * t * (3.0 - 2.0 * t), -6.0 * t * (1.0 - t) / (s_hi - s_lo)


@njit(cache=True)
def _on_segment(e, c, u, h):
    """The point of the segment c -/+ h u closest to e."""
    t = min(max(_dot(_sub(e, c), u), -h), h)
    return _add(c, _mul(u, t))


@njit(cache=True)
def _normal_spring(i, j, si, sj, ci, cj, k, gamma, scale, x, v, w, F, T, d):
    """Spring-dashpot k, gamma along cj -> ci (ci on element i, cj on j), applied times scale at the
    middle of the two and added to rows si (i's) and sj (j's) of F and T: returns (normal force,
    overlap, normal, contact point)."""
    dv = _sub(ci, cj)
    dist = math.sqrt(_dot(dv, dv))
    cp = _mul(_add(ci, cj), 0.5)
    if dist >= d or dist <= 0.0:
        return 0.0, 0.0, (0.0, 0.0, 1.0), cp
    n = _mul(dv, 1.0 / dist)
    delta = d - dist
    ri, rj = _sub(cp, _row(x, i)), _sub(cp, _row(x, j))
    vr = _sub(_add(_row(v, i), _cross(_row(w, i), ri)), _add(_row(v, j), _cross(_row(w, j), rj)))
    fn = scale * (k * delta - gamma * _dot(vr, n))
    f = _mul(n, fn)
    _addto(F, si, f)
    _addto(F, sj, _mul(f, -1.0))
    _addto(T, si, _cross(ri, f))
    _addto(T, sj, _cross(rj, _mul(f, -1.0)))
    return fn, delta, n, cp


@njit(cache=True)
def _near_parallel_pair(k, i, j, si, sj, c1, c2, wgt, dwds, x, u, v, w, phist, prm, F, T):
    """The blended contact of a near-parallel pair whose paper's closest points are c1 (on i), c2
    (on j) and whose axes overlap along their bisector, added to rows si and sj of F and T; returns
    the elastic energy, or -1.0 when the axes do not overlap (then the paper's contact applies
    alone, and nothing was added)."""
    h, d = prm[P_H], 2.0 * prm[P_R]
    kk, gam = prm[P_K], prm[P_GN]
    xi_, xj_, ui, uj = _row(x, i), _row(x, j), _row(u, i), _row(u, j)
    cs = _dot(ui, uj)
    sg = 1.0 if cs >= 0.0 else -1.0
    m = _add(ui, _mul(uj, sg))
    m = _mul(m, 1.0 / math.sqrt(_dot(m, m)))
    ca = _dot(ui, m)
    pi_, pj_ = _dot(xi_, m), _dot(xj_, m)
    if abs(pi_ - pj_) >= 2.0 * h * ca:
        return -1.0
    # the ends of the overlap along m, each an end point of one element (the one further in)
    u1 = 0.0
    fsum, wsum = 0.0, 0.0
    pt, nt = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if wgt < 1.0:
        fn, de, ne, cpe = _normal_spring(i, j, si, sj, c1, c2, kk, gam, 1.0 - wgt, x, v, w, F, T, d)
        u1 = 0.5 * kk * de * de
        fsum += fn
        we = (1.0 - wgt) * kk * de
        wsum += we
        pt, nt = _add(pt, _mul(cpe, we)), _add(nt, _mul(ne, we))
    u2 = 0.0
    for end in range(2):
        side = -1.0 if end == 0 else 1.0
        on_i = (pi_ >= pj_) if end == 0 else (pi_ <= pj_)
        if on_i:
            ci = _add(xi_, _mul(ui, side * h))
            cj = _on_segment(ci, xj_, uj, h)
        else:
            cj = _add(xj_, _mul(uj, side * sg * h))
            ci = _on_segment(cj, xi_, ui, h)
        fn, de, ne, cpe = _normal_spring(i, j, si, sj, ci, cj, 0.5 * kk, 0.5 * gam, wgt, x, v, w, F, T, d)
        u2 += 0.25 * kk * de * de
        fsum += fn
        we = wgt * 0.5 * kk * de
        wsum += we
        pt, nt = _add(pt, _mul(cpe, we)), _add(nt, _mul(ne, we))
    # the blend's own torque: -u x dU/du with U = U1 + w (U2 - U1), w a function of 1 - (ui.uj)^2
    if dwds != 0.0:
        tq = _mul(_cross(ui, uj), 2.0 * cs * dwds * (u2 - u1))
        _addto(T, si, tq)
        _addto(T, sj, _mul(tq, -1.0))
    if wsum <= 0.0:  # only the middle of a crossing at a tiny angle overlaps (< 2e-3 d)
        phist[k, 0] = phist[k, 1] = phist[k, 2] = 0.0
        return 0.0
    # one tangential spring at the normal forces' centre
    pt = _mul(pt, 1.0 / wsum)
    nt = _mul(nt, 1.0 / math.sqrt(_dot(nt, nt)))
    ri, rj = _sub(pt, xi_), _sub(pt, xj_)
    vr = _sub(_add(_row(v, i), _cross(_row(w, i), ri)), _add(_row(v, j), _cross(_row(w, j), rj)))
    hist = (phist[k, 0], phist[k, 1], phist[k, 2])
    ft, xi = _tangential(nt, vr, hist, prm[P_KT], gam, prm[P_MU] * abs(fsum), prm[P_DT])
    phist[k, 0], phist[k, 1], phist[k, 2] = xi
    _addto(F, si, ft)
    _addto(F, sj, _mul(ft, -1.0))
    _addto(T, si, _cross(ri, ft))
    _addto(T, sj, _cross(rj, _mul(ft, -1.0)))
    return u1 + wgt * (u2 - u1) + 0.5 * prm[P_KT] * _dot(xi, xi)


def _pair_loop_py(x, u, v, w, active, pairs, npairs, phist, prm, Fb, Tb, eb, ob, wake):
    """Each listed pair k (elements i < j): its contact force and torques written to rows 2k (on i)
    and 2k + 1 (on j) of Fb and Tb, its elastic energy to eb[k] and its overlap / d to ob[k] (-1.0
    when apart, the rows then untouched). Two sleepers are skipped, their history kept; a sleeper
    pushed by more than P_WAKE by an awake element is flagged in ``wake``. The loop's body is
    written out, not a call: a call with this many arrays costs more than the contact itself."""
    for k in prange(npairs):
        i, j = pairs[k, 0], pairs[k, 1]
        if not (active[i] and active[j]):
            for a in range(NH):
                phist[k, a] = 0.0
            eb[k], ob[k] = 0.0, -1.0
            continue
        if active[i] == 2 and active[j] == 2:  # both asleep: nothing moves, the history waits
            eb[k], ob[k] = 0.0, -1.0
            continue
        r, h, d = prm[P_R], prm[P_H], 2.0 * prm[P_R]
        reach = 2.0 * (h + r)
        xi_, xj_ = _row(x, i), _row(x, j)
        dc = _sub(xi_, xj_)
        if _dot(dc, dc) >= reach * reach:  # enclosing spheres apart
            for a in range(NH):
                phist[k, a] = 0.0
            eb[k], ob[k] = 0.0, -1.0
            continue
        ui, uj = _row(u, i), _row(u, j)
        ai, bi = _sub(xi_, _mul(ui, h)), _add(xi_, _mul(ui, h))
        aj, bj = _sub(xj_, _mul(uj, h)), _add(xj_, _mul(uj, h))
        s, t = closest_params(ai, bi, aj, bj)
        c1 = _add(ai, _mul(_sub(bi, ai), s))
        c2 = _add(aj, _mul(_sub(bj, aj), t))
        dv = _sub(c1, c2)
        dist = math.sqrt(_dot(dv, dv))
        if dist >= d:
            for a in range(NH):
                phist[k, a] = 0.0
            eb[k], ob[k] = 0.0, -1.0
            continue
        si, sj = 2 * k, 2 * k + 1
        for a in range(3):
            Fb[si, a] = Fb[sj, a] = Tb[si, a] = Tb[sj, a] = 0.0
        if dist > 1e-12 * d:
            n = _mul(dv, 1.0 / dist)
        else:  # axes crossing exactly: any direction normal to both
            n = _cross(ui, uj)
            nn = math.sqrt(_dot(n, n))
            n = _mul(n, 1.0 / nn) if nn > 0.0 else (0.0, 0.0, 1.0)
        delta = d - dist
        cs = _dot(ui, uj)
        wgt, dwds = near_parallel_weight(1.0 - cs * cs, h, d)
        cp = _mul(_add(c1, c2), 0.5)
        ri, rj = _sub(cp, xi_), _sub(cp, xj_)
        vr = _sub(_add(_row(v, i), _cross(_row(w, i), ri)), _add(_row(v, j), _cross(_row(w, j), rj)))
        e = -1.0
        if wgt > 0.0 and dist > 1e-12 * d:
            e = _near_parallel_pair(k, i, j, si, sj, c1, c2, wgt, dwds, x, u, v, w, phist, prm, Fb, Tb)
        if e < 0.0:  # the paper's contact (not a near-parallel line contact)
            hist = (phist[k, 0], phist[k, 1], phist[k, 2])
            f, hn, e = _spring_dashpot_slider(n, delta, vr, hist, prm[P_K], prm[P_KT], prm[P_GN], prm[P_MU],
                                              prm[P_DT])
            phist[k, 0], phist[k, 1], phist[k, 2] = hn
            _addto(Fb, si, f)
            _addto(Fb, sj, _mul(f, -1.0))
            _addto(Tb, si, _cross(ri, f))
            _addto(Tb, sj, _cross(rj, _mul(f, -1.0)))
        eb[k], ob[k] = e, delta / d
        if active[i] == 1 and active[j] == 1:  # both awake: the force a sleeper's push is measured from
            phist[k, 3], phist[k, 4], phist[k, 5] = Fb[si, 0], Fb[si, 1], Fb[si, 2]
        else:  # one asleep: its load changed (the force on i, either contact's), or struck, it wakes
            df = (Fb[si, 0] - phist[k, 3], Fb[si, 1] - phist[k, 4], Fb[si, 2] - phist[k, 5])
            if _dot(df, df) > prm[P_WAKE] ** 2 or _dot(vr, vr) > prm[P_WAKEV] ** 2:
                wake[i if active[i] == 2 else j] = 1


def _wall_loop_py(x, u, v, w, act, whist, prm, F, T, ew, ow):
    """Each active element i (the list act) against the floor (z = 0) and the vessel's cylindrical
    wall, from each end sphere of its segment, added to F[i] and T[i]. An element lying along a wall (flat on the floor,
    upright against the cylinder) is one line contact: each end's spring and dashpot halved,
    blended in the angle as for near-parallel pairs (U = (1 - w/2) sum 1/2 k delta^2, with the
    blend's torque), so a flat landing is one contact. ew[i, 2 end + wall] is each contact's
    energy (NaN: none); ow[i] is its worst overlap / d (0 without contact)."""
    for t in prange(act.shape[0]):
        i = act[t]
        r, h, d = prm[P_R], prm[P_H], 2.0 * prm[P_R]
        R = prm[P_VR]
        floor = prm[P_FLOOR] > 0.0
        kk = prm[P_K]
        worst = 0.0
        xi_, ui = _row(x, i), _row(u, i)
        wf, dwf = near_parallel_weight(ui[2] * ui[2], h, d) if floor else (0.0, 0.0)
        wc, dwc = near_parallel_weight(1.0 - ui[2] * ui[2], h, d) if R > 0.0 else (0.0, 0.0)
        en_f, en_c = 0.0, 0.0
        for end in range(2):
            ew[i, 2 * end] = ew[i, 2 * end + 1] = np.nan
            pe = _add(xi_, _mul(ui, h if end else -h))
            if floor:
                delta = r - pe[2]
                if delta > 0.0:
                    ew[i, 2 * end] = _wall_contact(i, end, pe, (0.0, 0.0, 1.0), delta, x, v, w, whist, F, T, prm,
                                                   1.0 - 0.5 * wf)
                    en_f += 0.5 * kk * delta * delta
                    worst = max(worst, delta / d)
                else:
                    whist[i, end, 0] = whist[i, end, 1] = whist[i, end, 2] = 0.0
            if R > 0.0:
                rho = math.sqrt(pe[0] * pe[0] + pe[1] * pe[1])
                delta = rho + r - R
                if delta > 0.0 and rho > 0.0:
                    n = (-pe[0] / rho, -pe[1] / rho, 0.0)
                    ew[i, 2 * end + 1] = _wall_contact(i, 2 + end, pe, n, delta, x, v, w, whist, F, T, prm,
                                                       1.0 - 0.5 * wc)
                    en_c += 0.5 * kk * delta * delta
                    worst = max(worst, delta / d)
                else:
                    whist[i, 2 + end, 0] = whist[i, 2 + end, 1] = whist[i, 2 + end, 2] = 0.0
        # -u x dU/du: the floor's w is of u_z^2, the cylinder's of 1 - u_z^2; u x z = (u_y, -u_x, 0)
        g = dwf * en_f * ui[2] - dwc * en_c * ui[2]
        if g != 0.0:
            _addto(T, i, (g * ui[1], -g * ui[0], 0.0))
        ow[i] = worst


def _joint_loop_py(x, u, p, v, w, jact, joints, prm, Fj, Tj, ej, jw):
    """Joint q (Appendix A): end b of element e to end a of element f2. Its forces and torques
    are written to rows 2q (on e) and 2q + 1 (on f2) of Fj and Tj, its stretch, bending and twist
    energies to ej[q], (opening / r, bend, |twist|) to jw[q]; for the joints jact of active elements."""
    for t in prange(jact.shape[0]):
        q = jact[t]
        e, f2 = joints[q, 0], joints[q, 1]
        r, h = prm[P_R], prm[P_H]
        kj, cj, kb, cb, kt, ct = prm[P_KJ], prm[P_CJ], prm[P_KB], prm[P_CB], prm[P_KTOR], prm[P_CTOR]
        se, sf = 2 * q, 2 * q + 1
        for a in range(3):
            Fj[se, a] = Fj[sf, a] = Tj[se, a] = Tj[sf, a] = 0.0
        xe, xf, ue, uf = _row(x, e), _row(x, f2), _row(u, e), _row(u, f2)
        we, wf = _row(w, e), _row(w, f2)
        pb, pa = _add(xe, _mul(ue, h)), _sub(xf, _mul(uf, h))
        re, rf = _sub(pb, xe), _sub(pa, xf)
        gap = _sub(pa, pb)
        dvel = _sub(_add(_row(v, f2), _cross(wf, rf)), _add(_row(v, e), _cross(we, re)))
        fj = _add(_mul(gap, kj), _mul(dvel, cj))  # on e, pulling its end towards the other's
        _addto(Fj, se, fj)
        _addto(Fj, sf, _mul(fj, -1.0))
        _addto(Tj, se, _cross(re, fj))
        _addto(Tj, sf, _cross(rf, _mul(fj, -1.0)))
        g2 = _dot(gap, gap)
        ej[q, 0] = 0.5 * kj * g2
        # bending: the angle between the axes, about their common normal
        cr = _cross(ue, uf)
        sn = math.sqrt(_dot(cr, cr))
        cs = _dot(ue, uf)
        theta = math.atan2(sn, cs)
        nb = (0.0, 0.0, 0.0)
        if sn > 0.0:
            nb = _mul(cr, 1.0 / sn)
            mb = _mul(nb, kb * theta)  # turns e towards f2, f2 towards e
            _addto(Tj, se, mb)
            _addto(Tj, sf, _mul(mb, -1.0))
        ej[q, 1] = 0.5 * kb * theta * theta
        # twist: e's reference direction carried onto f2's axis by the smallest rotation, then
        # its angle to f2's about f2's axis
        pe_ = _row(p, e)
        if sn > 0.0:
            pe_ = _rotate(pe_, nb, cs, sn)
        pf = _row(p, f2)
        phi = math.atan2(_dot(_cross(pe_, pf), uf), _dot(pe_, pf))
        mt = _mul(uf, kt * phi)
        _addto(Tj, se, mt)
        _addto(Tj, sf, _mul(mt, -1.0))
        ej[q, 2] = 0.5 * kt * phi * phi
        # damping on the relative angular velocity, split along and across the mean axis
        um = _add(ue, uf)
        um = _mul(um, 1.0 / math.sqrt(_dot(um, um)))
        dw = _sub(wf, we)
        dwa = _dot(dw, um)
        dwp = _sub(dw, _mul(um, dwa))
        md = _add(_mul(dwp, cb), _mul(um, ct * dwa))
        _addto(Tj, se, md)
        _addto(Tj, sf, _mul(md, -1.0))
        jw[q, 0], jw[q, 1], jw[q, 2] = math.sqrt(g2) / r, theta, abs(phi)


def _omegas_py(L, u, w, prm):
    for i in prange(L.shape[0]):
        w[i, 0], w[i, 1], w[i, 2] = omega_of(_row(L, i), _row(u, i), prm[P_IAX], prm[P_ITR])


_pair_loop_par, _pair_loop_ser = _twins(_pair_loop_py)
_wall_loop_par, _wall_loop_ser = _twins(_wall_loop_py)
_joint_loop_par, _joint_loop_ser = _twins(_joint_loop_py)
_omegas_par, _omegas_ser = _twins(_omegas_py)


@njit(cache=True)
def active_lists(active, joints, awake=False):
    """(the elements in the simulation, the joints between two of them), each in increasing order:
    the parallel loops share these out evenly (a pour's active elements are the first ones). With
    ``awake``, only the awake ones (active 1): those integrated, with walls and joints evaluated."""
    act = np.empty(active.shape[0], np.int64)
    n = 0
    for i in range(active.shape[0]):
        if active[i] == 1 or (active[i] and not awake):
            act[n] = i
            n += 1
    jact = np.empty(joints.shape[0], np.int64)
    nj = 0
    for q in range(joints.shape[0]):
        a, b = active[joints[q, 0]], active[joints[q, 1]]
        if (a == 1 and b == 1) or (a and b and not awake):
            jact[nj] = q
            nj += 1
    return act[:n], jact[:nj]


@njit(cache=True)
def touching(x, u, pairs, npairs, prm):
    """Which listed pairs are in contact now (axis segments closer than d): for the driver's sleep
    rule at a check."""
    r, h = prm[P_R], prm[P_H]
    d2 = (2.0 * r) ** 2
    out = np.zeros(npairs, np.bool_)
    for k in range(npairs):
        i, j = pairs[k, 0], pairs[k, 1]
        ai, bi = _sub(_row(x, i), _mul(_row(u, i), h)), _add(_row(x, i), _mul(_row(u, i), h))
        aj, bj = _sub(_row(x, j), _mul(_row(u, j), h)), _add(_row(x, j), _mul(_row(u, j), h))
        s, t = closest_params(ai, bi, aj, bj)
        dv = _sub(_add(ai, _mul(_sub(bi, ai), s)), _add(aj, _mul(_sub(bj, aj), t)))
        out[k] = _dot(dv, dv) < d2
    return out


@njit(cache=True)
def _body_forces(v, w, active, mode, prm, F, T):
    """Gravity and the single-fibre tests' extra damping."""
    mg = prm[P_M] * prm[P_G]
    cv, cw = prm[P_CV], prm[P_CW]
    for i in range(v.shape[0]):
        if active[i] == 1:
            F[i, 2] -= mg
            if cv > 0.0 and mode[i] == 0:
                F[i, 0] -= cv * v[i, 0]
                F[i, 1] -= cv * v[i, 1]
                F[i, 2] -= cv * v[i, 2]
            if cw > 0.0 and mode[i] == 0:
                T[i, 0] -= cw * w[i, 0]
                T[i, 1] -= cw * w[i, 1]
                T[i, 2] -= cw * w[i, 2]


@njit(cache=True)
def compute_forces(x, u, p, v, L, w, active, mode, pairs, npairs, phist, whist, joints, prm, F, T, stats,
                   par=False):
    """Forces and torques on every element at the current positions and (half-step) velocities
    (and w, the angular velocities, from L and u)."""
    if par:
        _omegas_par(L, u, w, prm)
    else:
        _omegas_ser(L, u, w, prm)
    act, jact = active_lists(active, joints, True)
    wake = np.zeros(active.shape[0], np.uint8)
    _forces(x, u, p, v, L, w, active, act, jact, mode, pairs, npairs, phist, whist, joints, prm, F, T, stats, par,
            wake)


@njit(cache=True)
def _forces(x, u, p, v, L, w, active, act, jact, mode, pairs, npairs, phist, whist, joints, prm, F, T, stats,
            par, wake):
    """compute_forces at known angular velocities w. Contacts, walls and joints are computed (in
    parallel with ``par``) each into its own rows; the sums onto elements, and of the energy, are
    then made in one fixed order (pairs in list order, then each element's walls, then joints,
    then gravity), so that the result is the same to the bit on any number of threads."""
    n_el = x.shape[0]
    nj = joints.shape[0]
    F[:, :] = 0.0
    T[:, :] = 0.0
    energy = 0.0
    worst = 0.0
    ncontact = 0
    # ---- element pairs from the neighbour list
    Fb = np.empty((2 * npairs, 3))
    Tb = np.empty((2 * npairs, 3))
    eb = np.empty(npairs)
    ob = np.empty(npairs)
    if par:
        _pair_loop_par(x, u, v, w, active, pairs, npairs, phist, prm, Fb, Tb, eb, ob, wake)
    else:
        _pair_loop_ser(x, u, v, w, active, pairs, npairs, phist, prm, Fb, Tb, eb, ob, wake)
    # the sums written out here and for the joints: a helper taking four arrays per contact costs
    # more than the sum (see _pair_loop_py)
    for k in range(npairs):
        if ob[k] >= 0.0:
            i, j = pairs[k, 0], pairs[k, 1]
            for a in range(3):
                F[i, a] += Fb[2 * k, a]
                F[j, a] += Fb[2 * k + 1, a]
                T[i, a] += Tb[2 * k, a]
                T[j, a] += Tb[2 * k + 1, a]
            energy += eb[k]
            ncontact += 1
            worst = max(worst, ob[k])
    # ---- floor and cylinder: each element's own rows, so added in place
    ew = np.empty((n_el, 4))
    ow = np.zeros(n_el)
    if par:
        _wall_loop_par(x, u, v, w, act, whist, prm, F, T, ew, ow)
    else:
        _wall_loop_ser(x, u, v, w, act, whist, prm, F, T, ew, ow)
    for i in act:
        for q in range(4):
            if not math.isnan(ew[i, q]):
                energy += ew[i, q]
                ncontact += 1
        worst = max(worst, ow[i])
    # ---- joints (Appendix A)
    Fj = np.empty((2 * nj, 3))
    Tj = np.empty((2 * nj, 3))
    ej = np.empty((nj, 3))
    jw = np.empty((nj, 3))
    if par:
        _joint_loop_par(x, u, p, v, w, jact, joints, prm, Fj, Tj, ej, jw)
    else:
        _joint_loop_ser(x, u, p, v, w, jact, joints, prm, Fj, Tj, ej, jw)
    gap_w, bend_w, twist_w = 0.0, 0.0, 0.0
    for q in jact:
        e, f2 = joints[q, 0], joints[q, 1]
        for a in range(3):
            F[e, a] += Fj[2 * q, a]
            F[f2, a] += Fj[2 * q + 1, a]
            T[e, a] += Tj[2 * q, a]
            T[f2, a] += Tj[2 * q + 1, a]
        energy += ej[q, 0]
        energy += ej[q, 1]
        energy += ej[q, 2]
        gap_w = max(gap_w, jw[q, 0])
        bend_w = max(bend_w, jw[q, 1])
        twist_w = max(twist_w, jw[q, 2])
    _body_forces(v, w, active, mode, prm, F, T)
    stats[0] = max(stats[0], worst)
    stats[1] = max(stats[1], gap_w)
    stats[2] = max(stats[2], bend_w)
    stats[3] = max(stats[3], twist_w)
    stats[4] = energy
    stats[6] = ncontact


def _pairs_by_chunk_py(x, u, act, fibre, cell, cstart, order, sx, sa, sb, dims, prm, nch, capc, buf, cnt):
    """Chunk c of the active elements act (consecutive in it) writes its pairs to
    buf[c capc:(c + 1) capc] in the order of a serial sweep over i, and its count (which may exceed
    capc) to cnt[c]. Cell q holds order[cstart[q]:cstart[q + 1]], in decreasing index, with their
    centres sx and end points sa, sb alongside (contiguous, so a cell is read in one pass)."""
    r, h, skin = prm[P_R], prm[P_H], prm[P_SKIN]
    cut = 2.0 * r + skin
    reach = 2.0 * (h + r) + skin
    # a centre farther than h + cut from segment i leaves its own segment (within h of it) farther
    # than cut: such j are passed over before the exact test; the margin keeps round-off out of it
    near2 = (h + cut) * (h + cut) * (1.0 + 1e-9) + 1e-300
    nact = act.shape[0]
    for c in prange(nch):
        m = 0
        base = c * capc
        for t in range(c * nact // nch, (c + 1) * nact // nch):
            i = act[t]
            xi_, ui = _row(x, i), _row(u, i)
            ai, bi = _sub(xi_, _mul(ui, h)), _add(xi_, _mul(ui, h))
            e = _sub(bi, ai)
            ee = _dot(e, e)
            for dx in range(-1, 2):
                cx = cell[i, 0] + dx
                if cx < 0 or cx >= dims[0]:
                    continue
                for dy in range(-1, 2):
                    cy = cell[i, 1] + dy
                    if cy < 0 or cy >= dims[1]:
                        continue
                    for dz in range(-1, 2):
                        cz = cell[i, 2] + dz
                        if cz < 0 or cz >= dims[2]:
                            continue
                        q = (cx * dims[1] + cy) * dims[2] + cz
                        for k in range(cstart[q], cstart[q + 1]):
                            j = order[k]
                            if j <= i:  # the rest of the cell is lower still
                                break
                            if fibre[j] == fibre[i]:
                                continue
                            xj_ = _row(sx, k)
                            dc = _sub(xi_, xj_)
                            if _dot(dc, dc) >= reach * reach:
                                continue
                            tp = _dot(_sub(xj_, ai), e) / ee if ee > 0.0 else 0.0
                            tp = min(max(tp, 0.0), 1.0)
                            dq = _sub(xj_, _add(ai, _mul(e, tp)))
                            if _dot(dq, dq) > near2:
                                continue
                            aj, bj = _row(sa, k), _row(sb, k)
                            s, tt = closest_params(ai, bi, aj, bj)
                            dv = _sub(_add(ai, _mul(e, s)), _add(aj, _mul(_sub(bj, aj), tt)))
                            if _dot(dv, dv) < cut * cut:
                                if m < capc:
                                    buf[base + m, 0] = i
                                    buf[base + m, 1] = j
                                m += 1
        cnt[c] = m


_pairs_by_chunk_par, _pairs_by_chunk_ser = _twins(_pairs_by_chunk_py)
N_CHUNKS = 64  # of the neighbour search; the list does not depend on it or on the thread count


@njit(cache=True)
def build_pairs(x, u, active, fibre, prm, cap, par=False):
    """Element pairs of different fibres whose axis segments are closer than d + skin: cells of the
    enclosing-sphere reach, the 27 around each element's cell, then the exact segment distance;
    ordered by the first element i, then by the cell of j (the 27 in x, y, z order), then by
    decreasing j (the same list for any number of threads). Returns (pairs, npairs); cap is the
    first guess of the list's length."""
    n_el = x.shape[0]
    r, h, skin = prm[P_R], prm[P_H], prm[P_SKIN]
    reach = 2.0 * (h + r) + skin
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    nact = 0
    for i in range(n_el):
        if active[i]:
            nact += 1
            for a in range(3):
                lo[a] = min(lo[a], x[i, a])
                hi[a] = max(hi[a], x[i, a])
    if nact < 2:
        return np.empty((16, 2), np.int64), 0
    size = reach
    dims = np.empty(3, np.int64)
    for a in range(3):
        dims[a] = max(1, int((hi[a] - lo[a]) / size) + 1)
    while dims[0] * dims[1] * dims[2] > 4 * nact + 64:  # sparse systems: fewer, larger cells
        size *= 1.5
        for a in range(3):
            dims[a] = max(1, int((hi[a] - lo[a]) / size) + 1)
    ncell = dims[0] * dims[1] * dims[2]
    # the active elements sorted by cell (counting sort), in decreasing index within a cell
    cell = np.zeros((n_el, 3), np.int64)
    cid = np.full(n_el, -1, np.int64)
    cstart = np.zeros(ncell + 1, np.int64)
    for i in range(n_el):
        if not active[i]:
            continue
        for a in range(3):
            cell[i, a] = min(dims[a] - 1, int((x[i, a] - lo[a]) / size))
        cid[i] = (cell[i, 0] * dims[1] + cell[i, 1]) * dims[2] + cell[i, 2]
        cstart[cid[i] + 1] += 1
    for q in range(ncell):
        cstart[q + 1] += cstart[q]
    fill = cstart[:ncell].copy()
    order = np.empty(nact, np.int64)
    sx = np.empty((nact, 3))
    sa = np.empty((nact, 3))
    sb = np.empty((nact, 3))
    for i in range(n_el - 1, -1, -1):
        if cid[i] < 0:
            continue
        k = fill[cid[i]]
        fill[cid[i]] += 1
        order[k] = i
        for a in range(3):
            sx[k, a] = x[i, a]
            sa[k, a] = x[i, a] - u[i, a] * h
            sb[k, a] = x[i, a] + u[i, a] * h
    nch = N_CHUNKS if par else 1
    act = active_lists(active, np.empty((0, 2), np.int64))[0]
    capc = 2 * max(cap, 16) // nch + 64
    cnt = np.zeros(nch, np.int64)
    while True:
        buf = np.empty((nch * capc, 2), np.int64)
        if par:
            _pairs_by_chunk_par(x, u, act, fibre, cell, cstart, order, sx, sa, sb, dims, prm, nch, capc, buf, cnt)
        else:
            _pairs_by_chunk_ser(x, u, act, fibre, cell, cstart, order, sx, sa, sb, dims, prm, nch, capc, buf, cnt)
        if cnt.max() <= capc:
            break
        capc = cnt.max() + cnt.max() // 4  # a chunk overflowed: again with room for the fullest
    npairs = cnt.sum()
    pairs = np.empty((max(npairs, 16), 2), np.int64)
    m = 0
    for c in range(nch):
        pairs[m:m + cnt[c]] = buf[c * capc:c * capc + cnt[c]]
        m += cnt[c]
    return pairs, npairs


@njit(cache=True)
def carry_history(old_pairs, old_n, old_hist, new_pairs, new_n, n_el):
    """History (every column) of the new list's pairs, taken over from the old list where a pair was
    there. Lists from build_pairs are ordered by their first element: each new pair then looks
    among the few old pairs of the same first element; any other list is matched by sorting."""
    nc = old_hist.shape[1]
    hist = np.zeros((max(new_n, 1), nc))
    if old_n == 0:
        return hist
    by_first = True
    for q in range(1, old_n):
        if old_pairs[q, 0] < old_pairs[q - 1, 0]:
            by_first = False
            break
    if by_first:
        first = np.zeros(n_el + 1, np.int64)  # old pairs of element i: first[i]:first[i + 1]
        for q in range(old_n):
            first[old_pairs[q, 0] + 1] += 1
        for i in range(n_el):
            first[i + 1] += first[i]
        for q in range(new_n):
            i, j = new_pairs[q, 0], new_pairs[q, 1]
            for o in range(first[i], first[i + 1]):
                if old_pairs[o, 1] == j:
                    for a in range(nc):
                        hist[q, a] = old_hist[o, a]
                    break
        return hist
    keys = old_pairs[:old_n, 0] * n_el + old_pairs[:old_n, 1]
    order = np.argsort(keys)
    sk = keys[order]
    for q in range(new_n):
        key = new_pairs[q, 0] * n_el + new_pairs[q, 1]
        pos = np.searchsorted(sk, key)
        if pos < old_n and sk[pos] == key:
            o = order[pos]
            for a in range(nc):
                hist[q, a] = old_hist[o, a]
    return hist


def _kick_drift_py(x, u, p, v, L, w, F, T, xb, ub, act, mode, prm, half_dt):
    """First half kick and drift of every active element (the list act), then its angular velocity
    at the new state (for the forces); returns the largest displacement of an element's end point
    since the neighbour list was built (a bound). Bodies written out, as in the force loops."""
    m, h = prm[P_M], prm[P_H]
    dt, i_ax, i_tr = prm[P_DT], prm[P_IAX], prm[P_ITR]
    worst = 0.0
    for t in prange(act.shape[0]):
        i = act[t]
        if mode[i] == 0:
            for a in range(3):
                v[i, a] += half_dt * F[i, a] / m
                L[i, a] += half_dt * T[i, a]
        if mode[i] == 2:  # turned about its own axis at the prescribed rate
            ang = prm[P_WDRIVE] * dt
            pi = _rotate(_row(p, i), _row(u, i), math.cos(ang), math.sin(ang))
            p[i, 0], p[i, 1], p[i, 2] = pi
        elif mode[i] == 0:
            ui, pi = _row(u, i), _row(p, i)
            for a in range(3):
                x[i, a] += dt * v[i, a]
            Li = _row(L, i)
            # exact free symmetric top: spin about the body axis, then precession about L
            alpha = _dot(Li, ui) * (1.0 / i_ax - 1.0 / i_tr) * dt
            if alpha != 0.0:
                pi = _rotate(pi, ui, math.cos(alpha), math.sin(alpha))
            lm = math.sqrt(_dot(Li, Li))
            if lm > 0.0:
                k = _mul(Li, 1.0 / lm)
                beta = lm / i_tr * dt
                c, sb = math.cos(beta), math.sin(beta)
                ui = _rotate(ui, k, c, sb)
                pi = _rotate(pi, k, c, sb)
            # keep the frame orthonormal against round-off
            ui = _mul(ui, 1.0 / math.sqrt(_dot(ui, ui)))
            pi = _sub(pi, _mul(ui, _dot(pi, ui)))
            pi = _mul(pi, 1.0 / math.sqrt(_dot(pi, pi)))
            u[i, 0], u[i, 1], u[i, 2] = ui
            p[i, 0], p[i, 1], p[i, 2] = pi
        w[i, 0], w[i, 1], w[i, 2] = omega_of(_row(L, i), _row(u, i), i_ax, i_tr)
        dx = math.sqrt((x[i, 0] - xb[i, 0]) ** 2 + (x[i, 1] - xb[i, 1]) ** 2 + (x[i, 2] - xb[i, 2]) ** 2)
        du = math.sqrt((u[i, 0] - ub[i, 0]) ** 2 + (u[i, 1] - ub[i, 1]) ** 2 + (u[i, 2] - ub[i, 2]) ** 2)
        worst = max(worst, dx + h * du)
    return worst


def _kick_limit_py(v, L, u, F, T, act, mode, prm, half_dt):
    """Second half kick, then the paper's angular-velocity limit: an element spinning faster than
    P_WLIM is slowed to it (with P_WFIBRE, _fibre_limit_py acts on each fibre instead)."""
    m, wlim = prm[P_M], prm[P_WLIM]
    per_element = prm[P_WFIBRE] == 0.0
    for t in prange(act.shape[0]):
        i = act[t]
        if mode[i] == 0:
            for a in range(3):
                v[i, a] += half_dt * F[i, a] / m
                L[i, a] += half_dt * T[i, a]
            if per_element and wlim < np.inf:
                wv = omega_of(_row(L, i), _row(u, i), prm[P_IAX], prm[P_ITR])
                wm = math.sqrt(_dot(wv, wv))
                if wm > wlim:
                    sc = wlim / wm
                    L[i, 0] *= sc
                    L[i, 1] *= sc
                    L[i, 2] *= sc


def _fibre_limit_py(x, v, L, u, act, starts, prm):
    """run.omega_limit_on = "fibre": the paper's limit on each fibre's rigid rotation. The fibre's
    angular velocity about its centre of mass, I_f^-1 L_f (its elements' spins and orbits, each
    element's inertia turned with its axis), slowed to P_WLIM by taking the excess rigid rotation
    dw off every element (v -= dw x r, L -= I dw): the centre's velocity and the bending and
    twisting of the joints are left as they are. ``starts``: where each fibre's elements begin in
    ``act`` (and its end), a fibre's elements contiguous."""
    m, wlim, i_ax, i_tr = prm[P_M], prm[P_WLIM], prm[P_IAX], prm[P_ITR]
    for f in prange(starts.shape[0] - 1):
        a0, a1 = starts[f], starts[f + 1]
        n = a1 - a0
        cx = cy = cz = vx = vy = vz = 0.0
        for t in range(a0, a1):
            i = act[t]
            cx, cy, cz = cx + x[i, 0] / n, cy + x[i, 1] / n, cz + x[i, 2] / n
            vx, vy, vz = vx + v[i, 0] / n, vy + v[i, 1] / n, vz + v[i, 2] / n  # the elements weigh the same
        lx = ly = lz = 0.0
        ixx = iyy = izz = ixy = ixz = iyz = 0.0
        da = i_ax - i_tr
        for t in range(a0, a1):
            i = act[t]
            rx, ry, rz = x[i, 0] - cx, x[i, 1] - cy, x[i, 2] - cz
            ux, uy, uz = v[i, 0] - vx, v[i, 1] - vy, v[i, 2] - vz
            lx += m * (ry * uz - rz * uy) + L[i, 0]
            ly += m * (rz * ux - rx * uz) + L[i, 1]
            lz += m * (rx * uy - ry * ux) + L[i, 2]
            rr = rx * rx + ry * ry + rz * rz
            ixx += i_tr + da * u[i, 0] * u[i, 0] + m * (rr - rx * rx)
            iyy += i_tr + da * u[i, 1] * u[i, 1] + m * (rr - ry * ry)
            izz += i_tr + da * u[i, 2] * u[i, 2] + m * (rr - rz * rz)
            ixy += da * u[i, 0] * u[i, 1] - m * rx * ry
            ixz += da * u[i, 0] * u[i, 2] - m * rx * rz
            iyz += da * u[i, 1] * u[i, 2] - m * ry * rz
        # I_f w = L_f, I_f symmetric: by its adjugate
        a00, a11, a22 = iyy * izz - iyz * iyz, ixx * izz - ixz * ixz, ixx * iyy - ixy * ixy
        a01, a02, a12 = ixz * iyz - ixy * izz, ixy * iyz - ixz * iyy, ixy * ixz - ixx * iyz
        det = ixx * a00 + ixy * a01 + ixz * a02
        wx = (a00 * lx + a01 * ly + a02 * lz) / det
        wy = (a01 * lx + a11 * ly + a12 * lz) / det
        wz = (a02 * lx + a12 * ly + a22 * lz) / det
        wm = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wm > wlim:
            s = 1.0 - wlim / wm
            dx, dy, dz = s * wx, s * wy, s * wz
            for t in range(a0, a1):
                i = act[t]
                rx, ry, rz = x[i, 0] - cx, x[i, 1] - cy, x[i, 2] - cz
                ud = da * (u[i, 0] * dx + u[i, 1] * dy + u[i, 2] * dz)
                v[i, 0] -= dy * rz - dz * ry
                v[i, 1] -= dz * rx - dx * rz
                v[i, 2] -= dx * ry - dy * rx
                L[i, 0] -= i_tr * dx + ud * u[i, 0]
                L[i, 1] -= i_tr * dy + ud * u[i, 1]
                L[i, 2] -= i_tr * dz + ud * u[i, 2]


@njit(cache=True)
def fibre_starts(act, fibre):
    """Where each fibre's elements begin in ``act`` (increasing element order), and its end."""
    out = np.empty(act.shape[0] + 1, np.int64)
    n = 0
    for t in range(act.shape[0]):
        if t == 0 or fibre[act[t]] != fibre[act[t - 1]]:
            out[n] = t
            n += 1
    out[n] = act.shape[0]
    return out[:n + 1]


_kick_drift_par, _kick_drift_ser = _twins(_kick_drift_py)
_kick_limit_par, _kick_limit_ser = _twins(_kick_limit_py)
_fibre_limit_par, _fibre_limit_ser = _twins(_fibre_limit_py)


@njit(cache=True)
def _rebuild(x, u, active, fibre, pairs, npairs, phist, xb, ub, prm, stats, par):
    """A new neighbour list with the old one's tangential history, and the positions it was built at."""
    n_el = x.shape[0]
    newp, newn = build_pairs(x, u, active, fibre, prm, max(npairs + npairs // 2, 8 * n_el), par)
    phist = carry_history(pairs, npairs, phist, newp, newn, n_el)
    xb[:, :] = x
    ub[:, :] = u
    stats[5] += 1
    return newp, newn, phist


@njit(cache=True)
def advance(nsteps, x, u, p, v, L, w, F, T, active, mode, fibre, joints, pairs, npairs, phist, whist,
            xb, ub, prm, stats, rebuild, par, wake):
    """Up to nsteps of kick-drift-kick. F and T hold the forces of the current state on entry and on
    return. The neighbour list is rebuilt when an end point may have moved half the skin (and at
    once if ``rebuild`` is 2; the forces alone are computed again if it is 1). With ``par`` the
    loops run on numba's threads (the same result to the bit). Returns at the end of the first step
    that flags a sleeping element in ``wake`` (zeroed on entry), for the driver to wake its fibre.
    Returns (pairs, npairs, phist, steps done)."""
    half = 0.5 * prm[P_DT]
    skin = prm[P_SKIN]
    act, jact = active_lists(active, joints, True)  # fixed within a call: the driver releases and wakes
    per_fibre = prm[P_WFIBRE] != 0.0
    starts = fibre_starts(act, fibre) if per_fibre else np.empty(0, np.int64)  # only the fibre limit reads it
    wake[:] = 0
    if rebuild == 2:
        pairs, npairs, phist = _rebuild(x, u, active, fibre, pairs, npairs, phist, xb, ub, prm, stats, par)
    if rebuild > 0:
        # the forces of the state as it stands, after a change from outside: no time passes, so no
        # tangential spring may grow by its slip (it grew at the step that reached this state)
        dt = prm[P_DT]
        prm[P_DT] = 0.0
        compute_forces(x, u, p, v, L, w, active, mode, pairs, npairs, phist, whist, joints, prm, F, T, stats, par)
        prm[P_DT] = dt
    done = 0
    for _ in range(nsteps):
        if par:
            moved = _kick_drift_par(x, u, p, v, L, w, F, T, xb, ub, act, mode, prm, half)
        else:
            moved = _kick_drift_ser(x, u, p, v, L, w, F, T, xb, ub, act, mode, prm, half)
        if moved > 0.5 * skin:
            pairs, npairs, phist = _rebuild(x, u, active, fibre, pairs, npairs, phist, xb, ub, prm, stats, par)
        _forces(x, u, p, v, L, w, active, act, jact, mode, pairs, npairs, phist, whist, joints, prm, F, T, stats,
                par, wake)
        if par:
            _kick_limit_par(v, L, u, F, T, act, mode, prm, half)
        else:
            _kick_limit_ser(v, L, u, F, T, act, mode, prm, half)
        if per_fibre and prm[P_WLIM] < np.inf:
            if par:
                _fibre_limit_par(x, v, L, u, act, starts, prm)
            else:
                _fibre_limit_ser(x, v, L, u, act, starts, prm)
        done += 1
        if (prm[P_WAKE] > 0.0 or prm[P_WAKEV] > 0.0) and wake.any():
            break
    _omegas_ser(L, u, w, prm)  # angular velocities of the state returned (end of the last step)
    return pairs, npairs, phist, done
