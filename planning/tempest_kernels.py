"""TEMPEST's compiled kernels: the backward minimum-required-energy recursion over one
leg, the forward extraction of its optimal actions, and the forward reachability
used to explain infeasibility. See `sunsync.planning.tempest` for the formulation.

Action codes: 0 = Wait (1 step where the rover stands: diffuse light only, since the
state does not hold the heading), 1 = Charge (`charge_steps` at the heading best at its
middle step), 2 + d * J + j = Drive move d at speed index j.
`prm` packs the floats: reserve_wh, capacity_wh, charge_eff, discharge_eff,
conversion_eff, dt_h, tie_tolerance_wh.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
INF = np.inf

WAIT = 0
CHARGE = 1
DRIVE0 = 2


@njit(cache=True)
def inverse_step(
    r_next: float, de_wh: float, reserve: float, cap: float, eta_c: float, eta_d: float
) -> float:
    """The least energy before a step that leaves at least r_next after it (and is at or
    above the reserve); inf when more than the capacity would be needed."""
    if not r_next <= cap:
        return INF
    r = r_next - de_wh * eta_c if de_wh > 0.0 else r_next - de_wh / eta_d
    if r < reserve:
        r = reserve
    if r > cap:
        return INF
    return r


@njit(cache=True)
def forward_step(e: float, de_wh: float, cap: float, eta_c: float, eta_d: float) -> float:
    """`datasets.rover.battery_step_wh` in energy terms."""
    e = e + (de_wh * eta_c if de_wh > 0.0 else de_wh / eta_d)
    return min(max(e, 0.0), cap)


@njit(cache=True)
def step_wh(
    normal: FloatArray,
    t: int,
    lit: bool,
    load_w: float,
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    conv: float,
    dt_h: float,
) -> float:
    """Battery-side net energy of one step (before charge/discharge efficiency)."""
    cos = normal[0] * sun[t, 0] + normal[1] * sun[t, 1] + normal[2] * sun[t, 2]
    direct = direct_w[t] * cos if (lit and cos > 0.0) else 0.0
    return ((direct + diffuse_w[t]) * conv - load_w) * dt_h


@njit(cache=True)
def better(r: float, p: float, best_r: float, best_p: float, tol: float) -> bool:
    """Lexicographic (required, peak) with a tolerance on each."""
    if r < best_r - tol:
        return True
    return r <= best_r + tol and p < best_p - tol


@njit(cache=True)
def better3(
    r: float, p: float, e: int, best_r: float, best_p: float, best_e: int, tol: float
) -> bool:
    """`better`, then the earlier end step among ties (a plan does not linger for nothing)."""
    if better(r, p, best_r, best_p, tol):
        return True
    if better(best_r, best_p, r, p, tol):
        return False
    return e < best_e


@njit(cache=True)
def evaluate(
    k: int,
    u: int | np.int64,
    R: FloatArray,
    P: FloatArray,
    T: NDArray[np.int32],
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
) -> tuple[int, float, float, int]:
    """The best action from (u, k): (code, required_wh, peak_wh, end step); code -1 when
    none. Ties in (required, peak) go to the earliest end of the plan."""
    K = R.shape[0] - 1
    reserve, cap, eta_c, eta_d, conv, dt_h, tol = (
        prm[0],
        prm[1],
        prm[2],
        prm[3],
        prm[4],
        prm[5],
        prm[6],
    )
    J = steps.shape[1]
    best_code, best_r, best_p, best_e = -1, INF, INF, K + 1
    for d in range(8):
        u2 = nbr[u, d]
        if u2 < 0:
            continue
        nx, ny, nz = dnorm[u, d, 0], dnorm[u, d, 1], dnorm[u, d, 2]
        for j in range(J):
            n = steps[d, j]
            if k + n > K:
                continue
            r = R[k + n, u2]
            if not r <= cap:
                continue
            p = P[k + n, u2]
            e = T[k + n, u2]
            ok = True
            for i in range(n - 1, -1, -1):
                t = k + i
                occ = u if 2 * i + 1 < n else u2
                lf = lit[t, occ]
                if (avoid_shadow and not lf) or not drive_ok[t]:
                    ok = False
                    break
                cos = nx * sun[t, 0] + ny * sun[t, 1] + nz * sun[t, 2]
                solar = diffuse_w[t] + (direct_w[t] * cos if (lf and cos > 0.0) else 0.0)
                de = (solar * conv - dload[u, d, j]) * dt_h  # = step_wh, inlined
                r = inverse_step(r, de, reserve, cap, eta_c, eta_d)
                if r == INF:
                    ok = False
                    break
                if r > p:
                    p = r
            if ok and better3(r, p, e, best_r, best_p, best_e, tol):
                best_code, best_r, best_p, best_e = DRIVE0 + d * J + j, r, p, e
    for code in (CHARGE, WAIT):
        m = charge_steps if code == CHARGE else 1
        if m <= 0 or k + m > K:
            continue
        r = R[k + m, u]
        if not r <= cap:
            continue
        p = P[k + m, u]
        e = T[k + m, u]
        h = best_h[k + m // 2, u]
        ok = True
        for i in range(m - 1, -1, -1):
            t = k + i
            lf = lit[t, u]
            if avoid_shadow and not lf:
                ok = False
                break
            de = step_wh(
                cnorm[u, h], t, lf and code == CHARGE, cload, sun, direct_w, diffuse_w, conv, dt_h
            )
            r = inverse_step(r, de, reserve, cap, eta_c, eta_d)
            if r == INF:
                ok = False
                break
            if r > p:
                p = r
        if ok and better3(r, p, e, best_r, best_p, best_e, tol):
            best_code, best_r, best_p, best_e = code, r, p, e
    return best_code, best_r, best_p, best_e


@njit(cache=True)
def solve_legs(
    R: FloatArray,
    P: FloatArray,
    T: NDArray[np.int32],
    k_min: int,
    k_max: int,
    goal_state: NDArray[np.int64],
    next_entry: NDArray[np.int64],
    end_R: FloatArray,
    end_P: FloatArray,
    end_T: NDArray[np.int32],
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
) -> None:
    """Fill R, P and T (K+1, N) for steps k_min..k_max, backward in time, for consecutive legs
    whose states are concatenated (columns). Leg g's goal state (goal_state[g], -1 if
    none) takes, at the same step, the values of the next leg's entry state
    (next_entry[g], -1 if impassable); the last leg's goal takes end_R/end_P/end_T
    (the terminal values, or a later leg's entry when one leg is searched again).

    Within a step every non-goal state depends only on later steps, so one loop covers
    all legs; the goal copies follow, last leg first. (Serial on purpose: a parallel loop
    per step needs a barrier per step, and on a shared 2-core machine that measured
    2.5x slower than one thread.)"""
    K = R.shape[0] - 1
    n = R.shape[1]
    G = goal_state.shape[0]
    is_goal = np.zeros(n, dtype=np.bool_)
    for g in range(G):
        if goal_state[g] >= 0:
            is_goal[goal_state[g]] = True
    for k in range(min(k_max, K), k_min - 1, -1):
        for u in range(n):
            if is_goal[u]:
                continue
            _, r, p, e = evaluate(
                k,
                u,
                R,
                P,
                T,
                nbr,
                steps,
                dnorm,
                dload,
                cnorm,
                cload,
                lit,
                best_h,
                sun,
                direct_w,
                diffuse_w,
                drive_ok,
                prm,
                charge_steps,
                avoid_shadow,
            )
            R[k, u] = r
            P[k, u] = p
            T[k, u] = e
        for g in range(G - 1, -1, -1):
            s = goal_state[g]
            if s < 0:
                continue
            if g == G - 1:
                R[k, s], P[k, s], T[k, s] = end_R[k], end_P[k], end_T[k]
            elif next_entry[g] >= 0:
                e = next_entry[g]
                R[k, s], P[k, s], T[k, s] = R[k, e], P[k, e], T[k, e]


@njit(cache=True)
def extract_leg(
    k: int,
    u: int,
    goal_l: int,
    R: FloatArray,
    P: FloatArray,
    T: NDArray[np.int32],
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
) -> tuple[NDArray[np.int64], NDArray[np.int64], int, int]:
    """Follow the optimal actions from (u, k) to the goal cell: (codes, start cells,
    end step, end cell). Stops early (end cell != goal_l) only if no action is feasible."""
    K = R.shape[0] - 1
    J = steps.shape[1]
    codes = np.empty(K + 1, dtype=np.int64)
    cells = np.empty(K + 1, dtype=np.int64)
    count = 0
    while u != goal_l:
        code, _, _, _ = evaluate(
            k,
            u,
            R,
            P,
            T,
            nbr,
            steps,
            dnorm,
            dload,
            cnorm,
            cload,
            lit,
            best_h,
            sun,
            direct_w,
            diffuse_w,
            drive_ok,
            prm,
            charge_steps,
            avoid_shadow,
        )
        if code < 0:
            break
        codes[count] = code
        cells[count] = u
        count += 1
        if code == WAIT:
            k += 1
        elif code == CHARGE:
            k += charge_steps
        else:
            d = (code - DRIVE0) // J
            k += steps[d, (code - DRIVE0) % J]
            u = nbr[u, d]
    return codes[:count], cells[:count], k, u


@njit(cache=True)
def _put_row(
    rows: NDArray[np.int64],
    s: int,
    t: int,
    c: int,
    a: int,
    b: int,
    i: int,
    n: int,
    h: int,
    occ: int,
    lf: bool,
) -> None:
    rows[s, 0] = t
    rows[s, 1] = c
    rows[s, 2] = a
    rows[s, 3] = b
    rows[s, 4] = i
    rows[s, 5] = n
    rows[s, 6] = h
    rows[s, 7] = occ
    rows[s, 8] = 1 if lf else 0


@njit(cache=True)
def expand_steps(
    codes: NDArray[np.int64],
    cells: NDArray[np.int64],
    k0: int,
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    prm: FloatArray,
    charge_steps: int,
) -> tuple[NDArray[np.int64], FloatArray]:
    """One row per time step of the actions: (t, code, from cell, to cell, sub-step,
    steps in the action, heading or move index, occupied cell, lit) and the step's
    net energy (Wh, before efficiencies) from the same arithmetic as the search."""
    J = steps.shape[1]
    conv, dt_h = prm[4], prm[5]
    total = 0
    for a in range(codes.shape[0]):
        c = codes[a]
        total += (
            1 if c == WAIT else (charge_steps if c == CHARGE else steps[(c - 2) // J, (c - 2) % J])
        )
    rows = np.empty((total, 9), dtype=np.int64)
    de = np.empty(total, dtype=np.float64)
    k = k0
    s = 0
    for a in range(codes.shape[0]):
        c, u = codes[a], cells[a]
        if c in (WAIT, CHARGE):
            m = 1 if c == WAIT else charge_steps
            h = best_h[k + m // 2, u]
            for i in range(m):
                t = k + i
                lf = lit[t, u]
                _put_row(rows, s, t, c, u, u, i, m, h, u, lf)
                de[s] = step_wh(
                    cnorm[u, h], t, lf and c == CHARGE, cload, sun, direct_w, diffuse_w, conv, dt_h
                )
                s += 1
            k += m
        else:
            d, j = (c - DRIVE0) // J, (c - DRIVE0) % J
            n = steps[d, j]
            u2 = nbr[u, d]
            for i in range(n):
                t = k + i
                occ = u if 2 * i + 1 < n else u2
                lf = lit[t, occ]
                _put_row(rows, s, t, c, u, u2, i, n, d, occ, lf)
                de[s] = step_wh(
                    dnorm[u, d], t, lf, dload[u, d, j], sun, direct_w, diffuse_w, conv, dt_h
                )
                s += 1
            k += n
    return rows, de


@njit(cache=True)
def required_chain(
    de: FloatArray, r_end: float, reserve: float, cap: float, eta_c: float, eta_d: float
) -> FloatArray:
    """Required energy before each step and at the end, backward from r_end."""
    out = np.empty(de.shape[0] + 1, dtype=np.float64)
    out[-1] = r_end
    r = r_end
    for i in range(de.shape[0] - 1, -1, -1):
        r = inverse_step(r, de[i], reserve, cap, eta_c, eta_d)
        out[i] = r
    return out


@njit(cache=True)
def relax_forward(
    E: FloatArray,
    k: int,
    u: int,
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
    use_energy: bool,
) -> None:
    """Push the energy E[k, u] along every move, charge and wait out of (u, k), keeping
    at each successor the most energy with which it can be reached. The most energy
    dominates because the battery step is monotone. With use_energy False every step
    costs nothing, so only time, shadow and Sun-elevation limits remain."""
    K = E.shape[0] - 1
    J = steps.shape[1]
    reserve, cap, eta_c, eta_d, conv, dt_h = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    e0 = E[k, u]
    for d in range(8):
        u2 = nbr[u, d]
        if u2 < 0:
            continue
        for j in range(J):
            n = steps[d, j]
            if k + n > K:
                continue
            e = e0
            ok = True
            for i in range(n):
                t = k + i
                occ = u if 2 * i + 1 < n else u2
                lf = lit[t, occ]
                if (avoid_shadow and not lf) or not drive_ok[t]:
                    ok = False
                    break
                if use_energy:
                    de = step_wh(
                        dnorm[u, d], t, lf, dload[u, d, j], sun, direct_w, diffuse_w, conv, dt_h
                    )
                    e = forward_step(e, de, cap, eta_c, eta_d)
                    if e < reserve:
                        ok = False
                        break
            if ok and e > E[k + n, u2]:
                E[k + n, u2] = e
    for code in (CHARGE, WAIT):
        m = charge_steps if code == CHARGE else 1
        if m <= 0 or k + m > K:
            continue
        h = best_h[k + m // 2, u]
        e = e0
        ok = True
        for i in range(m):
            t = k + i
            lf = lit[t, u]
            if avoid_shadow and not lf:
                ok = False
                break
            if use_energy:
                de = step_wh(
                    cnorm[u, h],
                    t,
                    lf and code == CHARGE,
                    cload,
                    sun,
                    direct_w,
                    diffuse_w,
                    conv,
                    dt_h,
                )
                e = forward_step(e, de, cap, eta_c, eta_d)
                if e < reserve:
                    ok = False
                    break
        if ok and e > E[k + m, u]:
            E[k + m, u] = e


@njit(cache=True)
def forward_leg(
    entry_l: int,
    entry_E: FloatArray,
    goal_l: int,
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
    use_energy: bool,
    n_cells: int,
) -> FloatArray:
    """Forward reachability over one leg: the most battery energy with which each
    (cell, step) can be reached (-inf: unreachable), from energies entry_E[k] at the
    entry cell; returns the series at the goal cell."""
    K = entry_E.shape[0] - 1
    E = np.full((K + 1, n_cells), -INF)
    if entry_l >= 0:
        for k in range(K + 1):
            E[k, entry_l] = entry_E[k]
    for k in range(K + 1):
        for u in range(n_cells):
            if E[k, u] == -INF or u == goal_l:
                continue
            relax_forward(
                E, k, u, nbr, steps, dnorm, dload, cnorm, cload, lit, best_h, sun,
                direct_w, diffuse_w, drive_ok, prm, charge_steps, avoid_shadow, use_energy,
            )  # fmt: skip
    out = np.full(K + 1, -INF)
    if goal_l >= 0:
        out[:] = E[:, goal_l]
    return out


@njit(cache=True)
def pick_start(R: FloatArray, P: FloatArray, tol: float) -> int:
    """Index of the best (required, peak) pair; the earliest among ties; -1 if none finite."""
    best, br, bp = -1, INF, INF
    for i in range(R.shape[0]):
        if R[i] < INF and better(R[i], P[i], br, bp, tol):
            best, br, bp = i, R[i], P[i]
    return best


@njit(cache=True)
def earliest_finish(
    k0: int,
    start_state: int,
    energy0: float,
    end_wh: float,
    goal_state: NDArray[np.int64],
    next_entry: NDArray[np.int64],
    nbr: NDArray[np.int64],
    steps: NDArray[np.int64],
    dnorm: FloatArray,
    dload: FloatArray,
    cnorm: FloatArray,
    cload: float,
    lit: NDArray[np.bool_],
    best_h: NDArray[np.int16],
    sun: FloatArray,
    direct_w: FloatArray,
    diffuse_w: FloatArray,
    drive_ok: NDArray[np.bool_],
    prm: FloatArray,
    charge_steps: int,
    avoid_shadow: bool,
) -> int:
    """The earliest step at which the final goal can be reached with >= end_wh, starting
    at (start_state, k0) with energy0 (-1: never). Forward over the concatenated legs,
    keeping the most energy per state (exact: the battery step is monotone), and stopping
    at the first step that reaches the final goal with enough energy."""
    K = lit.shape[0] - 1
    n = nbr.shape[0]
    G = goal_state.shape[0]
    E = np.full((K + 1, n), -INF)
    E[k0, start_state] = energy0
    is_goal = np.zeros(n, dtype=np.bool_)
    for g in range(G):
        if goal_state[g] >= 0:
            is_goal[goal_state[g]] = True
    for k in range(k0, K + 1):
        for g in range(G):  # arriving at goal g is being at the next leg's entry
            s = goal_state[g]
            if s < 0:
                continue
            if g == G - 1:
                if E[k, s] >= end_wh:
                    return k
            elif next_entry[g] >= 0 and E[k, s] > E[k, next_entry[g]]:
                E[k, next_entry[g]] = E[k, s]
        for u in range(n):
            if E[k, u] == -INF or is_goal[u]:
                continue
            relax_forward(
                E, k, u, nbr, steps, dnorm, dload, cnorm, cload, lit, best_h, sun,
                direct_w, diffuse_w, drive_ok, prm, charge_steps, avoid_shadow, True,
            )  # fmt: skip
    return -1
