"""The contact model of the mesh: which tooth pairs carry load, and the clearances outside the path.

This module owns the contact configurations (:data:`FULL` ... :data:`BACK`), the contact functions
of each tooth pair (:func:`contact_margins`: release at ``F_j = 0`` with the damping force included,
engagement when the gap has closed and the force would push, the back flank beyond the backlash),
the configuration after a contact event (:func:`config_after`) and across a segment boundary
(:func:`segment_transition`: the pairs move up a slot at a pair entry), and the geometric
clearances the dynamics need outside the nominal path of contact: a broken tooth's tip-corner gap
(:class:`GapTable`) and, with manufacturing errors, the tip-corner clearance of any pair before its
entry and after its exit (:class:`CornerTable`). The formulation follows Kahraman & Singh (1990,
JSV 142) for the clearance and Kahraman & Blankenship (1997) for the time-varying mesh; the force is
clipped at release so that the mesh never pulls (``docs/physics.md`` §8).
"""

from __future__ import annotations

import numpy as np

__all__ = ["FREE", "S0", "S1", "FULL", "BACK", "SLOTS", "ALL_DRIVE", "contact_sign", "contact_margins",
           "contact_ok", "contact_margin", "contact_margin_rate", "config_after", "segment_transition", "CornerTable",
           "GapTable"]

#: contact configurations: bit j set = the pair in slot j is loaded on the drive flank. Slot 0: the
#: pair that entered at the start of the mesh period; slot 1: the previous pair (nominal contact in
#: double contact, its leaving tip corner after its exit); slot 2: the next pair's entering tip corner
#: before its entry; slot 3: the pair before the previous one, its leaving tip corner (double contact
#: only). Slots 1 (after exit), 2 and 3 exist with manufacturing errors only. BACK = the back flank.
FREE, S0, S1, FULL, BACK = 0, 1, 2, 3, 16
SLOTS = (0, 1, 2, 3)
ALL_DRIVE = 15


def contact_sign(config: int, present=(True, True, False, False), has_k=(True, True, False, False)) -> int:
    """The ``contact`` output of a configuration: 1 drive flank, 0 separated, -1 back flank.

    A slot whose pair has no stiffness in the segment (a broken tooth) carries nothing, loaded or not.
    """
    if config == BACK:
        return -1
    for j in SLOTS:
        if config >> j & 1 and present[j] and has_k[j]:
            return 1
    return 0


def contact_margins(mm, g: int, config: int, dte: float, dted: float, drive, back):
    """Contact functions that must stay >= 0 in ``config`` at one instant: ``[(key, value)]``.

    ``drive[j]`` = ``(e_j, e_j')`` of slot j's pair (None where absent), ``back = (e_b, e_b')`` the
    stiffness-weighted error of the back flank. Keys: ``("r", j)`` a loaded pair j
    (``f_j = delta_j + beta delta_j'``, released when it reaches 0), ``("e", j)`` an unloaded pair
    (``-min(delta_j, f_j)``: engaged when both are > 0), ``("rb",)`` the loaded back flank,
    ``("eb",)`` the free back flank (only while no pair is loaded).
    """
    beta = mm.beta
    db = -(dte + back[0]) - mm.backlash
    dbd = -(dted + back[1])
    if config == BACK:
        return [(("rb",), db + beta * dbd)]
    hk = mm.seg_has_k[g]
    out = []
    loaded = False
    for j in SLOTS:
        ex = drive[j]
        if ex is None or not hk[j]:
            continue
        d = dte + ex[0]
        f = d + beta * (dted + ex[1])
        if config >> j & 1:
            loaded = True
            out.append((("r", j), f))
        else:
            out.append((("e", j), -min(d, f)))
    if not loaded:
        out.append((("eb",), -min(db, db + beta * dbd)))
    return out


def contact_ok(mm, g: int, config: int, exc, dte: float, dted: float, clock: float):
    """True if no contact function of :func:`contact_margins` is negative at mesh deflection ``dte``
    and rate ``dted``, ``clock`` s after the excitation polynomials ``exc`` (per slot and the back
    flank ``(e, e', e'')``; None: none) were set. The same functions evaluated inline without building
    the list: the stepper runs this twice per substep."""
    beta = mm.beta
    if exc is None:
        if config == FULL:
            return dte + beta * dted >= 0.0
        b0 = b1 = 0.0
    else:
        t = clock
        eb = exc[4]
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2])
        b1 = eb[1] + t * eb[2]
    db = -(dte + b0) - mm.backlash
    dbd = -(dted + b1)
    if config == BACK:
        return db + beta * dbd >= 0.0
    hk = mm.seg_has_k[g]
    pres = mm.seg_slots[g]
    loaded = False
    for j in (0, 1, 2, 3):
        if exc is None:
            if not pres[j] or not hk[j]:
                continue
            d = dte
            f = d + beta * dted
        else:
            ex = exc[j]
            if ex is None or not hk[j]:
                continue
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]))
            f = d + beta * (dted + (ex[1] + t * ex[2]))
        if config >> j & 1:
            loaded = True
            if f < 0.0:         # a loaded pair would pull: release
                return False
        elif d > 0.0 and f > 0.0:   # an unloaded pair has closed and would push: engage
            return False
    if not loaded and db > 0.0 and db + beta * dbd > 0.0:   # the back flank has closed
        return False
    return True


def contact_margin(mm, g: int, config: int, exc, dte: float, dted: float, clock: float, key):
    """The contact function ``key`` of :func:`contact_margins` (0 if ``config`` has none), evaluated
    alone (event location calls it once per trial advance); arguments as :func:`contact_ok`."""
    beta = mm.beta
    t = clock
    kind = key[0]
    if kind == "r" or kind == "e":
        if config == BACK:
            return 0.0
        j = key[1]
        if (kind == "r") != bool(config >> j & 1) or not mm.seg_has_k[g][j]:
            return 0.0
        if exc is None:
            if not mm.seg_slots[g][j]:
                return 0.0
            d = dte
            f = d + beta * dted
        else:
            ex = exc[j]
            if ex is None:
                return 0.0
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]))
            f = d + beta * (dted + (ex[1] + t * ex[2]))
        return f if kind == "r" else -min(d, f)
    if exc is None:
        b0 = b1 = 0.0
    else:
        eb = exc[4]
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2])
        b1 = eb[1] + t * eb[2]
    db = -(dte + b0) - mm.backlash
    dbd = -(dted + b1)
    if kind == "rb":
        return db + beta * dbd if config == BACK else 0.0
    if config == BACK:
        return 0.0
    hk = mm.seg_has_k[g]
    pres = mm.seg_slots[g]
    for j in (0, 1, 2, 3):       # "eb" exists only while no pair is loaded
        if config >> j & 1 and hk[j] and (pres[j] if exc is None else exc[j] is not None):
            return 0.0
    return -min(db, db + beta * dbd)


def contact_margin_rate(mm, g: int, config: int, exc, dte: float, dted: float, dte_rate: float,
                        dted_rate: float, clock: float, key) -> float:
    """The time derivative (1/s times the margin's unit) of :func:`contact_margin`'s function ``key``,
    given the rates ``dte_rate`` (m/s) and ``dted_rate`` (m/s^2) of DTE and its rate; the branch of a
    ``-min(d, f)`` is the one :func:`contact_margin` takes (0 where it returns 0). For the event
    search's Newton steps (an estimate: the search decides on the margins' signs alone)."""
    beta = mm.beta
    t = clock
    kind = key[0]
    if kind == "r" or kind == "e":
        if config == BACK:
            return 0.0
        j = key[1]
        if (kind == "r") != bool(config >> j & 1) or not mm.seg_has_k[g][j]:
            return 0.0
        if exc is None:
            if not mm.seg_slots[g][j]:
                return 0.0
            d = dte
            f = d + beta * dted
            dr = dte_rate
            fr = dr + beta * dted_rate
        else:
            ex = exc[j]
            if ex is None:
                return 0.0
            d = dte + (ex[0] + t * (ex[1] + 0.5 * t * ex[2]))
            f = d + beta * (dted + (ex[1] + t * ex[2]))
            dr = dte_rate + (ex[1] + t * ex[2])
            fr = dr + beta * (dted_rate + ex[2])
        if kind == "r":
            return fr
        return -(fr if f < d else dr)
    if exc is None:
        b0 = b1 = b2 = 0.0
    else:
        eb = exc[4]
        b0 = eb[0] + t * (eb[1] + 0.5 * t * eb[2])
        b1 = eb[1] + t * eb[2]
        b2 = eb[2]
    db = -(dte + b0) - mm.backlash
    dbd = -(dted + b1)
    dbr = -(dte_rate + b1)
    dbdr = -(dted_rate + b2)
    if kind == "rb":
        return dbr + beta * dbdr if config == BACK else 0.0
    if config == BACK:
        return 0.0
    hk = mm.seg_has_k[g]
    pres = mm.seg_slots[g]
    for j in (0, 1, 2, 3):
        if config >> j & 1 and hk[j] and (pres[j] if exc is None else exc[j] is not None):
            return 0.0
    return -((dbr + beta * dbdr) if db + beta * dbd < db else dbr)


def config_after(config: int, key) -> int:
    """The configuration after the contact event ``key`` of :func:`contact_margins`."""
    if key[0] == "r":
        return config & ~(1 << key[1])
    if key[0] == "e":
        return (config | (1 << key[1])) & ALL_DRIVE
    return FREE if key[0] == "rb" else BACK


def segment_transition(mm, g_prev: int, g_new: int, forward: bool, config: int):
    """The configuration after crossing from segment ``g_prev`` into ``g_new``, and the slots whose
    pair must be tested for contact there (``[slot, ...]``: keep it loaded if ``delta > 0`` and
    ``delta + beta delta' >= 0``, else unload it).

    Forward over a pair entry the pairs move up one slot (slot 0 -> 1); the entering pair is slot 2's
    (continuous, with tip-corner contact) or is tested; backward the reverse. Any pair that gains
    stiffness at the boundary (a broken tooth's bridge, a corner contact, a pair reappearing in
    reverse) is tested too. The back flank stays.
    """
    if config == BACK:
        return BACK, []
    sp, sn = mm.seg_slots[g_prev], mm.seg_slots[g_new]
    kp, kn = mm.seg_has_k[g_prev], mm.seg_has_k[g_new]
    test = []
    if not mm.extended:   # nominal pairs only (slots 0, 1): FULL stays FULL while all pairs carry
        if forward and mm.seg_is_entry[g_new]:
            new = ((config & 1) << 1) | 1
            test.append(0)
            prev_k = (False, kp[0])
        elif (not forward) and mm.seg_is_entry[g_prev]:
            new = (config >> 1) & 1
            prev_k = (sp[1] and kp[1], False)
        else:
            new = config & 3
            prev_k = (kp[0], sp[1] and kp[1])
        for j in (0, 1):
            if sn[j] and kn[j] and not prev_k[j] and j not in test:
                new |= 1 << j
                test.append(j)
        return new, test
    if forward and mm.seg_is_entry[g_new]:
        # slot 0 -> 1, 1 (leaving corner) -> 3, 2 (entering corner) -> 0
        new = ((config & 1) << 1) | (((config >> 1) & 1) << 3)
        carry = [False, kp[0], False, sp[1] and kp[1]]
        if sp[2]:
            new |= (config >> 2) & 1
            carry[0] = kp[2]
        else:
            new |= 1
            test.append(0)
    elif (not forward) and mm.seg_is_entry[g_prev]:
        # the reverse: 1 -> 0, 3 -> 1, 0 -> 2
        new = ((config >> 1) & 1) | (((config >> 3) & 1) << 1) | ((config & 1) << 2)
        carry = [sp[1] and kp[1], sp[3] and kp[3], kp[0], False]
    else:
        new = config & ALL_DRIVE
        carry = [sp[j] and kp[j] for j in SLOTS]
    for j in SLOTS:
        if not sn[j]:
            new &= ~(1 << j)
        elif kn[j] and not carry[j] and j not in test:
            new |= 1 << j
            test.append(j)
    return new, test


def _corner_gap_interpolant(pair, side: str, deg: int, width_rad: float):
    """The degree-``deg`` Chebyshev interpolant on ``[0, width_rad]`` of
    :func:`~gearte_physics.geometry.corner_gap_m` (``side``): numpy's ``Chebyshev.interpolate`` (the
    definition), or the same interpolation in C through the kernel's library where loaded
    (:func:`gearte_physics.kernel.corner_gap_series`: libm's trigonometry and the sums in index order,
    so that the native build's tables are the same to the bit; the two agree to rounding, 1e-15 m)."""
    from numpy.polynomial import Chebyshev
    from .geometry import corner_gap_m
    from .kernel import corner_gap_series
    coef = corner_gap_series(pair, side, deg, width_rad)
    if coef is not None:
        return Chebyshev(coef, domain=[0.0, width_rad])
    return Chebyshev.interpolate(lambda d: corner_gap_m(pair, np.clip(d, 0.0, None), side), deg,
                                 domain=[0.0, width_rad])


class CornerTable:
    """Tip-corner clearance of a pair outside its path of contact (exact involute geometry,
    :func:`gearte_physics.geometry.corner_gap_m`), as Chebyshev interpolants over one mesh period of
    pinion rotation before the entry ("enter") and after the exit ("leave"), with two derivatives.

    A pair whose manufacturing error exceeds this clearance is in tip-corner contact there (the
    entering gear tip corner on the pinion flank, or the leaving pinion tip corner on the gear flank).
    """

    N_CELLS = 2048

    def __init__(self, pair, span_rad: float):
        self.span = float(span_rad)
        n = self.N_CELLS
        self.dx = self.span / n
        self.inv_dx = n / self.span
        d = np.arange(n + 1) * self.dx
        self.tab = {}
        for side in ("leave", "enter"):
            c = _corner_gap_interpolant(pair, side, 48, self.span)
            self.tab[side] = (c(d).tolist(), c.deriv(1)(d).tolist(), c.deriv(2)(d).tolist())

    def at(self, side: str, d: float):
        """``(g, dg/dd, d2g/dd2)`` at ``d`` rad off the path (clipped to [0, span]): second-order
        Taylor series from the nearest of 2048 nodes (interpolation error < 1e-13 m)."""
        if d <= 0.0:
            d = 0.0
        elif d > self.span:
            d = self.span
        i = int(d * self.inv_dx + 0.5)
        G, G1, G2 = self.tab[side]
        t = d - i * self.dx
        g2 = G2[i]
        return G[i] + t * (G1[i] + 0.5 * t * g2), G1[i] + t * g2, g2


class GapTable:
    """The tip-corner gap over a broken tooth's single-contact stretch, tabulated for the integrator.

    ``phi`` is the pinion angle from the start of the broken tooth's mesh period; the stretch is
    ``[D, P]``. Branch 1 ("leave", ``phi <= phi_x``): the leaving pair's pinion tip corner,
    ``g = g_leave(phi - D)``; branch 2 ("enter"): the entering pair's gear tip corner,
    ``g = g_enter(P - phi)``; ``phi_x`` is where they are equal (the maximum gap; a kink, which the
    model makes a segment boundary). Each branch is a degree-32 Chebyshev interpolant of the exact
    :func:`~gearte_physics.geometry.corner_gap_m` (error < 1e-14 m), sampled with its first two
    derivatives on 512 cells for a second-order Taylor evaluation from the nearest node.

    With tip relief the relieved corners stand back by their full amounts: branch 1 gains the
    pinion's ``tip_relief_pinion_m``, branch 2 the gear's ``tip_relief_gear_m`` (m; 0 = unmodified,
    the same table as before), and ``phi_x`` moves to where the relieved branches are equal.
    """

    N_CELLS = 512

    def __init__(self, pair, tip_relief_pinion_m: float = 0.0, tip_relief_gear_m: float = 0.0):
        from .roots import brentq
        self.P = P = float(pair.mesh_period_rad)
        self.D = D = float(pair.double_contact_rad)
        self.W = W = P - D
        self.cheb = {}
        for side in ("leave", "enter"):
            self.cheb[side] = _corner_gap_interpolant(pair, side, 32, W)
        if tip_relief_pinion_m or tip_relief_gear_m:     # relieved corners: constant offsets
            self.cheb = {"leave": self.cheb["leave"] + float(tip_relief_pinion_m),
                         "enter": self.cheb["enter"] + float(tip_relief_gear_m)}
        cl, ce = self.cheb["leave"], self.cheb["enter"]
        lo, hi = float(cl(0.0) - ce(W)), float(cl(W) - ce(0.0))
        if lo >= 0.0:         # (unequal reliefs only) the leaving corner stands further back throughout
            x = 0.0
        elif hi <= 0.0:       # ... or the entering one
            x = W
        else:
            x = brentq(lambda d: float(cl(d) - ce(W - d)), 0.0, W, xtol=1e-15, rtol=1e-15)
        self.phi_x = D + x
        self.max_gap_m = float(cl(x))
        n = self.N_CELLS
        self.dx = W / n
        self.inv_dx = n / W
        d = np.arange(n + 1) * self.dx
        self.tab = {}
        for br, side in ((1, "leave"), (2, "enter")):
            c = self.cheb[side]
            self.tab[br] = (c(d).tolist(), c.deriv(1)(d).tolist(), c.deriv(2)(d).tolist())

    def local(self, branch, phi):
        """``(g, dg/dphi, d2g/dphi2)`` on branch 1 (leave) or 2 (enter) at stretch angle ``phi`` (float)."""
        if branch == 1:
            d, s = phi - self.D, 1.0
        else:
            d, s = self.P - phi, -1.0
        if d <= 0.0:
            d = 0.0
        elif d > self.W:
            d = self.W
        i = int(d * self.inv_dx + 0.5)
        G, G1, G2 = self.tab[branch]
        t = d - i * self.dx
        g2 = G2[i]
        return G[i] + t * (G1[i] + 0.5 * t * g2), s * (G1[i] + t * g2), g2

    def stretch_gap_m(self, phi):
        """Gap (m) at stretch angle(s) ``phi`` in [0, P] (0 outside ``(D, P)``), from the interpolants."""
        phi = np.asarray(phi, dtype=float)
        inside = (phi > self.D) & (phi < self.P)
        pc = np.clip(phi, self.D, self.P)
        g = np.where(pc <= self.phi_x, self.cheb["leave"](pc - self.D), self.cheb["enter"](self.P - pc))
        return np.where(inside, np.maximum(g, 0.0), 0.0)
