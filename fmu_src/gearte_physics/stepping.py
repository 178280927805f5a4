"""The exact stepper's careful path: pieces inside a segment, exact splitting at the stiffness jumps
(angle events) and at contact changes (state events), and the contact logic per tooth pair.

This module owns :class:`Stepper`, the part of :class:`~gearte_physics.dynamics.GearPairSimulator`
that advances the state when the fast path (one CF4 step from the tables) does not apply: a substep
that crosses a segment boundary is split there (Newton on the propagated pinion angle, to 1e-13 s); a
piece in which a contact function changes sign is split at its root (bracketed Newton iteration on
the exactly propagated state with the function's rate, to 1e-13 s: :meth:`Stepper._locate`), the
configuration switches there and the rest of the piece runs on the new configuration's tables. Contact functions per pair j (``delta_j = DTE + e_j``, the
pair's compression, ``f_j = delta_j + beta delta_j'``, its force per unit stiffness):

    loaded pair        releases when f_j reaches 0 (the force, damping included, falls to 0)
    unloaded pair      engages when delta_j > 0 and f_j > 0 (gap closed, force would push)
    back flank         delta_b = -(DTE + e) - b, the same two rules, aggregated over the pairs

so the mesh force never pulls (Kahraman & Singh 1990's clearance function with the damping force
clipped at release, as in Kahraman & Blankenship 1997's time-varying mesh). The configuration also
follows the pairs across segment boundaries (a new pair enters as slot 0 and engages if it is in
contact; slot 0 becomes slot 1).
"""

from __future__ import annotations

import math

import numpy as np

from .contact import contact_margin, contact_margin_rate, contact_ok
from .exact_step import N_LEVELS, expm_batch
from .mesh_model import (BACK, E0, E1, E2, FREE, FULL, OM, TH, U, VU, VYG, VYP, YG, YP, config_after,
                         contact_margins, segment_transition)

__all__ = ["Stepper", "hermite_root"]

_RING_STEPS = 20             # steps of short substeps after an impact or a separation (dynamics.step)

_TAYLOR_TOL = 1e-13          # truncation bound of Taylor remainders on the stiffest mode (energy-exact)
_NEWTON_TOL_S = 1e-13        # angle crossing located to this time accuracy
_EVENT_TOL_S = 1e-13         # contact events located to this time accuracy
#: an event search's probe stays at least this far inside its bracket, so that a probe next to a
#: converged end closes the bracket (Brent's step of at least the tolerance)
_EVENT_PROBE_S = 0.5 * _EVENT_TOL_S
#: the rows of A whose products with the state give the rates of DTE (U, YP, YG) and of its rate
#: (VU, VYP, VYG): the contact functions' time derivatives for the event search's Newton steps
_DTE_ROWS = [U, YP, YG, VU, VYP, VYG]
#: a backward Newton correction r < 0 over tables with stiff real modes is taken as exp(r A) only
#: while |r| omega_max is at most this (it amplifies their rounding by up to exp(|r| omega_max));
#: beyond it the piece is re-propagated forward from its start (Stepper._substep_events)
_BACKWARD_X_MAX = 1.0


def hermite_root(a, fa, ra, b, fb, rb):
    """A root in [a, b] of the cubic with values fa >= 0 > fb and slopes ra, rb at a and b (its
    Hermite interpolant): Newton on the cubic from the secant's root, bisection where a step leaves
    the cubic's bracket, until a step is at most 1e-15 of the interval (at most 30 steps). Scalar
    arithmetic only, in the order the kernel's C follows."""
    h = b - a
    da = h * ra
    db = h * rb
    lo = 0.0
    hi = 1.0
    x = fa / (fa - fb)
    for _ in range(30):
        x2 = x * x
        x3 = x2 * x
        p = ((2.0 * x3 - 3.0 * x2 + 1.0) * fa + (x3 - 2.0 * x2 + x) * da + (3.0 * x2 - 2.0 * x3) * fb
             + (x3 - x2) * db)
        if p >= 0.0:
            lo = x
        else:
            hi = x
        dp = (6.0 * x2 - 6.0 * x) * (fa - fb) + (3.0 * x2 - 4.0 * x + 1.0) * da + (3.0 * x2 - 2.0 * x) * db
        if dp != 0.0 and abs(p) <= 1e-15 * abs(dp):     # converged: the Newton step is at most 1e-15
            break
        xn = x - p / dp if dp != 0.0 else -1.0
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-15:
            x = xn
            break
        x = xn
    return a + x * h


class Stepper:
    """Mixin of GearPairSimulator: careful stepping, angle and contact events (module docstring)."""

    # ---- the careful path: pieces, crossings, energy -------------------------------------------
    def _cell(self, tab, theta):
        """(node index, weight) of absolute angle theta in the current segment."""
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c = (theta - self._base - start) * invdx
        i = int(c)
        if i < 0:
            i = 0
        elif i >= mmax:
            i = mmax - 1
        return off + i, c - i

    def _apply_level(self, z, tab, lv, theta0, om):
        """Advance by h/2**lv from angle theta0 at speed om.

        CF4 (two half-duration entries at 1/6 and 5/6 of the piece) for pieces >= h/2, exponential
        midpoint for the shorter ones (their 2nd-order error is below 1e-4 of the step's).
        """
        d = tab.h / (1 << lv)
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c0 = (theta0 - self._base - start) * invdx
        if lv <= 1:
            Ph = tab.Phi[lv + 1]
            for frac in (0.16666666666666666, 0.8333333333333334):
                c = c0 + om * d * frac * invdx
                i = int(c)
                if i < 0:
                    i = 0
                elif i >= mmax:
                    i = mmax - 1
                if self.track_energy:
                    self._track_piece(z, tab, off + i, c - i, 0.5 * d)
                y = Ph[off + i:off + i + 2] @ z
                z = y[0] + (c - i) * (y[1] - y[0])
            return z
        c = c0 + 0.5 * om * d * invdx
        i = int(c)
        if i < 0:
            i = 0
        elif i >= mmax:
            i = mmax - 1
        if self.track_energy:
            self._track_piece(z, tab, off + i, c - i, d)
        y = tab.Phi[lv][off + i:off + i + 2] @ z
        return y[0] + (c - i) * (y[1] - y[0])

    def _apply_taylor(self, z, tab, theta_mid, r, nearest=False):
        """exp(r A(theta_mid)) z by a Taylor series, order chosen from |r| (r may be negative).

        ``nearest`` freezes A at the nearest node (for the Newton corrections, |r| < ~1e-7 s).
        """
        i, w = self._cell(tab, theta_mid)
        T = tab.T_stack
        if T is not None and not self.track_energy:
            # sum_k (r/q)^k M_k z with the nodes' stacks M_k = (q A)^k / k!, interpolated in angle
            if nearest:
                y = T[i + 1 if w > 0.5 else i] @ z
            else:
                yy = T[i:i + 2] @ z
                y = yy[0] + w * (yy[1] - yy[0])
            return np.power(r / tab.quantum, tab._tpow) @ y.reshape(tab._nt, z.size)
        if nearest and not self.track_energy:
            A = tab.A[i + 1] if w > 0.5 else tab.A[i]
        else:
            A = tab.A[i] + w * (tab.A[i + 1] - tab.A[i])
            if self.track_energy:
                self._track_piece(z, tab, i, w, r, A)
        x = abs(r) * tab.omega_max
        if x > 1.0:          # too stiff for a short series: exact exponential (rare: very stiff modes)
            s = self.model.scale
            E = expm_batch((A * (1.0 / s)[:, None] * s[None, :]) * r)
            return (E * s[:, None] * (1.0 / s)[None, :]) @ z
        order = 1
        err = x * x / 2.0
        while err > _TAYLOR_TOL and order < 16:
            order += 1
            err *= x / (order + 1)
        t = z
        out = z
        for k in range(1, order + 1):
            t = (A @ t) * (r / k)
            out = out + t
        return out

    def _lag_after(self, tab, d, f):
        """Update the stiff modes' coefficient lags after a piece of duration d frozen f before its end.

        Each stiff modal coordinate relaxes (rate r) towards the slow manifold of the coefficients it
        sees; its lag is the time since the coefficients it has effectively relaxed to.
        """
        if self._lag_tau:
            self._lag = [C / (1.0 - B) for B, C in tab.bulk_lag(self._lag_tau)]
            self._lag_tau = 0.0
        lag = self._lag
        for j, rate in enumerate(tab.stiff_rates):
            e = math.exp(-rate * d)
            lag[j] = e * (lag[j] + d) + (1.0 - e) * f

    def _boundary_step(self, z, tab, side_end, r):
        """exp(r A_b) z next to the current segment's end (side_end) or start boundary; |r| <= q."""
        if r > 0:
            self._lag_after(tab, r, 0.5 * r)
        else:
            self._lag_after(tab, 0.0, 0.0)
            self._lag = [x + r for x in self._lag]
        if not tab.taylor_ok:
            i = tab.nodes_per_segment_end[self._g] if side_end else tab.off[self._g]
            s = self.model.scale
            E = expm_batch((tab.A[i] * (1.0 / s)[:, None] * s[None, :]) * r)
            return (E * s[:, None] * (1.0 / s)[None, :]) @ z
        R = tab.R_end[self._g] if side_end else tab.R_start[self._g]
        y = (R @ z).reshape(-1, z.size)
        return np.power(r / tab.quantum, tab._npow) @ y

    def _advance(self, z, dt, lv0, tab, side=None):
        """Advance by dt >= 0 within the current segment: binary table pieces + a remainder.

        ``side`` says where the piece touches a segment boundary, so that the sub-quantum remainder
        is taken there from the boundary's Taylor table: ``"end"`` / ``"start"`` (the piece ends at
        the segment's end / start boundary: remainder last; forward / reverse rotation),
        ``"from_start"`` / ``"from_end"`` (the piece begins at that boundary: remainder first), or
        None (remainder by a Taylor series of the interpolated A at its own angle).
        """
        th0 = z[TH]
        om0 = z[OM]
        h = tab.h
        q = tab.quantum
        nq = int(dt / q)
        r = dt - nq * q
        if self.track_energy or side is None or r > q:
            return self._advance_generic(z, dt, lv0, tab, th0, om0)
        t = 0.0
        if (side == "from_start" or side == "from_end") and r > 1e-15:
            z = self._boundary_step(z, tab, side == "from_end", r)
            t = r
        # binary pieces, inlined (this is the hot part of a jump step)
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c0 = (th0 - self._base - start) * invdx
        dci = om0 * invdx
        Phi = tab.Phi
        for lv in range(lv0, N_LEVELS):
            d = h / (1 << lv)
            if dt - t >= d * (1.0 - 1e-12):
                if lv <= 1:
                    Ph = Phi[lv + 1]
                    for frac in (0.16666666666666666, 0.8333333333333334):
                        c = c0 + dci * (t + d * frac)
                        i = int(c)
                        if i < 0:
                            i = 0
                        elif i >= mmax:
                            i = mmax - 1
                        y = Ph[off + i:off + i + 2] @ z
                        z = y[0] + (c - i) * (y[1] - y[0])
                    self._lag_after(tab, d, d * 0.16666666666666666)
                else:
                    c = c0 + dci * (t + 0.5 * d)
                    i = int(c)
                    if i < 0:
                        i = 0
                    elif i >= mmax:
                        i = mmax - 1
                    y = Phi[lv][off + i:off + i + 2] @ z
                    z = y[0] + (c - i) * (y[1] - y[0])
                    self._lag_after(tab, d, 0.5 * d)
                t += d
        r = dt - t
        if r > 1e-15:
            if side == "end" or side == "start":
                z = self._boundary_step(z, tab, side == "end", r)
            else:
                z = self._apply_taylor(z, tab, th0 + om0 * (t + 0.5 * r), r)
        return z

    def _advance_generic(self, z, dt, lv0, tab, th0, om0):
        t = 0.0
        h = tab.h
        for lv in range(lv0, N_LEVELS):
            d = h / (1 << lv)
            if dt - t >= d * (1.0 - 1e-12):
                z = self._apply_level(z, tab, lv, th0 + om0 * t, om0)
                t += d
        r = dt - t
        if r > 1e-15:
            z = self._apply_taylor(z, tab, th0 + om0 * (t + 0.5 * r), r)
        return z

    def _careful_state(self):
        """What the careful path changes besides z (configuration, its tables, the excitation
        polynomials and their clock, the stiff modes' lags, the ring count, the energy book), for
        :meth:`_restore_careful_state`."""
        return (self._config, self._tab, self._exc, self._clock, list(self._lag), self._lag_tau,
                self._fast_contact, self._ring, self._energy.copy() if self.track_energy else None,
                self._K_last if self.track_energy else None)

    def _restore_careful_state(self, saved):
        """Undo the careful path back to :meth:`_careful_state`'s ``saved`` (a copy stays there)."""
        (self._config, self._tab, self._exc, self._clock, lag, self._lag_tau, self._fast_contact,
         self._ring, energy, K_last) = saved
        self._lag = list(lag)
        if energy is not None:
            self._energy, self._K_last = energy.copy(), K_last

    def _next_segment(self, forward=True):
        mm = self.model
        if forward:
            self._g += 1
            if self._g >= mm.n_seg:
                self._g = 0
                self._base += self._two_pi
        else:
            self._g -= 1
            if self._g < 0:
                self._g = mm.n_seg - 1
                self._base -= self._two_pi
        self._tab.ensure(self._g)

    def _substep_events(self, z, tau, lv, tab):
        """One substep of length tau, split exactly at every jump it crosses (either direction)."""
        t = 0.0
        after = None            # boundary side the current piece starts from (after a crossing)
        for _guard in range(64):
            rem = tau - t
            if rem <= 0.0:
                break
            th = z[TH]
            om = z[OM]
            if om > 0.0:
                b = self._base + self._sse[self._g]
                near = th + om * rem * 1.05 + 2e-4 >= b
                side, fwd = "end", True
            elif om < 0.0:
                b = self._base + self._ssa[self._g]
                near = th + om * rem * 1.05 - 2e-4 <= b
                side, fwd = "start", False
            else:
                near = False
            if not near:
                z = self._advance_c(z, rem, lv, after)
                break
            t1 = (b - th) / om
            if t1 < 0.0:
                t1 = 0.0
            # the piece's start, for re-propagating forward instead of stepping back in time (a
            # backward exponential amplifies stiff modes by exp(|lambda| |r|))
            zp0, cfg0, clock0, lag0 = z, self._config, self._clock, (list(self._lag), self._lag_tau)
            start0 = self._careful_state()
            if t1 >= rem:
                zr = self._advance_c(z, rem, lv, after)
                if (zr[TH] < b) if fwd else (zr[TH] > b):
                    z = zr
                    break
                z, t1 = zr, rem
            else:
                z = self._advance_c(z, t1, lv, side if after is None else None)
            tab = self._tab     # a contact event inside may have changed the configuration
            crossed = True
            for _ in range(6):
                r = (b - z[TH]) / z[OM]
                if abs(r) < _NEWTON_TOL_S:
                    break
                if t1 + r > rem:      # the crossing lies beyond this substep
                    if rem - t1 > 0:
                        z = self._advance(z, rem - t1, lv, tab, side)
                        self._clock += rem - t1
                    t1 = rem
                    crossed = (z[TH] >= b) if fwd else (z[TH] <= b)
                    if crossed:
                        continue
                    break
                if r < 0.0 and t1 + r < 0.0:
                    r = -t1
                if r < 0.0 and not tab.taylor_ok and not self.track_energy and self._config == cfg0:
                    self._lag, self._lag_tau = list(lag0[0]), lag0[1]
                    z = self._advance(zp0, t1 + r, lv, tab, None)
                    t1 += r
                    self._clock = clock0 + t1
                    continue
                if r < 0.0 and tab.stiff_seen and -r * tab.omega_max > _BACKWARD_X_MAX:
                    # a contact event inside the piece changed the configuration (or the energy is
                    # booked), and the tables' stiff real modes forbid a step back: exp(-r A) amplifies
                    # them by exp(|lambda| |r|), e.g. exp(537) for 1e10 1/s (1 g masses on 1e7 N s/m
                    # bearings) and an overshoot r = -54 ns. The piece again from its start, forward
                    # to the crossing, through its contact events (only Python meets this: the
                    # compiled kernel hands the careful path of such tables back)
                    self._restore_careful_state(start0)
                    z = self._advance_c(zp0.copy(), t1 + r, lv, None)
                    tab = self._tab
                    t1 += r
                    continue
                if self.track_energy or abs(r) > tab.quantum:
                    z = self._apply_taylor(z, tab, z[TH] + 0.5 * z[OM] * r, r)
                else:
                    z = self._boundary_step(z, tab, fwd, r)
                t1 += r
                self._clock += r
            t += t1
            if not crossed:
                break
            self._next_segment(fwd)
            after = "from_start" if fwd else "from_end"
            self._on_segment_change(z, fwd)
            tab = self._tab
            if self.track_energy:
                self._param_jump(z, self._coeffs_now()[0])
        return z

    def _near_gap(self, th, om, h):
        """True if the current segment is a gap segment or the step may reach one."""
        gapseg = self._gap_seg
        g = self._g
        if gapseg[g]:
            return True
        n = len(gapseg)
        if om > 0.0:
            return bool(gapseg[(g + 1) % n]) and th + 1.05 * om * h + 2e-4 >= self._base + self._sse[g]
        if om < 0.0:
            return bool(gapseg[g - 1]) and th + 1.05 * om * h - 2e-4 <= self._base + self._ssa[g]
        return False


    # ---- contact ------------------------------------------------------------------------------
    def _cycle(self):
        """Mesh cycles since theta = 0 of the current segment's period (selects the gear tooth)."""
        return int(round(self._base / self._two_pi)) * self.model.z1 + self.model.segments[self._g][0]

    def _refresh_excitation(self, z, tab=None, book=True, fresh=False):
        """Reset the excitation polynomial (E0, E1, E2) of z (in place) and the per-pair excitation
        polynomials of the contact functions, from the current angles and configuration.

        With energy tracking, the strain energy the reset changes (the previous polynomial's
        extrapolation error) is booked as excitation (parametric) work when ``book``. ``fresh``: the
        configuration has just changed, so the excitation states in z belong to another one; they are
        set once without the pinion's angular acceleration before it is evaluated from z.
        """
        mm = self.model
        self._clock = 0.0
        d0 = float(mm.m_row @ z) if self.track_energy else 0.0
        cfg = self._config
        if not mm.has_sources:
            z[E0] = mm.backlash if cfg == BACK else 0.0
            z[E1] = 0.0
            z[E2] = 0.0
            self._exc = None
        else:
            tab = self._tab if tab is None else tab
            th = float(z[TH])
            om = float(z[OM])
            thg = (mm.Rb1 * th - z[U]) / mm.Rb2
            omg = (mm.Rb1 * om - z[VU]) / mm.Rb2
            cyc = self._cycle()
            ks = mm.pair_stiffness_slope(self._g, mm.local_angle(self._g, th))
            if fresh:
                drive, back = mm.slot_excitation(self._g, cyc, th, om, 0.0, thg, omg)
                z[E0], z[E1], z[E2] = mm.excitation_state(self._g, cfg, th, om, drive, back, ks)
            i, w = self._cell(tab, th)
            Ar = tab.A_om
            a0, a1 = (Ar[i:i + 2] @ z).tolist()
            alpha = a0 + w * (a1 - a0)
            drive, back = mm.slot_excitation(self._g, cyc, th, om, alpha, thg, omg)
            z[E0], z[E1], z[E2] = mm.excitation_state(self._g, cfg, th, om, drive, back, ks)
            b0, b1 = back[0], back[1]
            w0 = ks[0][0] if b0 is not None else 0.0
            w1 = ks[1][0] if b1 is not None else 0.0
            if w0 + w1 <= 0.0:
                w0, w1 = 1.0, (1.0 if b1 is not None else 0.0)
            sw = w0 + w1
            if b0 is None and b1 is None:
                bk = (0.0, 0.0, 0.0)
            elif b1 is None:
                bk = ((w0 * b0[0] + 0) / sw, (w0 * b0[1] + 0) / sw, (w0 * b0[2] + 0) / sw)
            elif b0 is None:
                bk = ((w1 * b1[0] + 0) / sw, (w1 * b1[1] + 0) / sw, (w1 * b1[2] + 0) / sw)
            else:
                bk = ((w0 * b0[0] + w1 * b1[0]) / sw, (w0 * b0[1] + w1 * b1[1]) / sw,
                      (w0 * b0[2] + w1 * b1[2]) / sw)
            self._exc = (drive[0], drive[1], drive[2], drive[3], bk)
        if self.track_energy and book:
            d1 = float(mm.m_row @ z)
            self._energy[5] += 0.5 * self._K_last * (d1 * d1 - d0 * d0)

    def _margins(self, z, clock):
        """Contact functions that must stay >= 0 in the current configuration, at state z and
        ``clock`` s after the last excitation refresh (:func:`mesh_model.contact_margins`)."""
        mm = self.model
        dte = z[U] + z[YP] - z[YG]
        dted = z[VU] + z[VYP] - z[VYG]
        exc = self._exc
        if exc is None:
            pres = mm.seg_slots[self._g]
            drive = [(0.0, 0.0) if p else None for p in pres]
            back = (0.0, 0.0)
        else:
            t = clock
            drive = [None if ex is None else (ex[0] + t * (ex[1] + 0.5 * t * ex[2]), ex[1] + t * ex[2])
                     for ex in exc[:4]]
            eb = exc[4]
            back = (eb[0] + t * (eb[1] + 0.5 * t * eb[2]), eb[1] + t * eb[2])
        return contact_margins(mm, self._g, self._config, dte, dted, drive, back)

    def _contact_ok(self, z, clock):
        """True if no contact function of :meth:`_margins` is negative at z."""
        return contact_ok(self.model, self._g, self._config, self._exc, z[U] + z[YP] - z[YG],
                          z[VU] + z[VYP] - z[VYG], clock)

    def _margin_of(self, z, clock, key):
        """The contact function ``key`` of :meth:`_margins` at z (0 if the configuration has none)."""
        return contact_margin(self.model, self._g, self._config, self._exc, z[U] + z[YP] - z[YG],
                              z[VU] + z[VYP] - z[VYG], clock, key)

    def _config_after(self, key):
        return config_after(self._config, key)

    def _advance_c(self, z, dt, lv, side):
        """Advance by dt inside the current segment, split exactly at every contact event."""
        for _guard in range(32):
            tab = self._tab
            c0 = self._clock
            saved = (list(self._lag), self._lag_tau, self._energy.copy(), self._K_last)
            z1 = self._advance(z, dt, lv, tab, side)
            if self._contact_ok(z1, c0 + dt):
                self._clock = c0 + dt
                return z1
            bad = [k for k, v in self._margins(z1, c0 + dt) if v < 0.0]
            if not bad:                 # not a sign change (a non-finite state: reported by step())
                self._clock = c0 + dt
                return z1
            # the earliest root among the violated functions (each bracketed on [0, dt])
            best_t, best_key = dt, bad[0]
            for key in bad:
                # z1 is the trial state at dt the bracket needs, unless the piece began at a boundary
                zb = z1 if side is None and best_t == dt else None
                t = self._locate(z, dt, lv, tab, c0, key, best_t, zb)
                if t < best_t or key is bad[0]:
                    if t <= best_t:
                        best_t, best_key = t, key
            # trial advances must leave no trace: lags and energy integrals as before the piece
            self._lag, self._lag_tau, self._energy, self._K_last = saved[0], saved[1], saved[2], saved[3]
            ze = self._advance(z, best_t, lv, tab, None) if best_t > 0.0 else z.copy()
            self._clock = c0 + best_t
            if self._exc is not None:
                # decide on the excitation evaluated afresh at the event (the polynomial from the last
                # refresh is second order): a root that was an extrapolation artefact is no event
                self._refresh_excitation(ze)
                if best_t > 1e-12 and self._margin_of(ze, 0.0, best_key) >= 0.0:
                    z = ze
                    dt -= best_t
                    if side in ("from_start", "from_end"):
                        side = None
                    if dt <= 1e-15:
                        return z
                    continue
            self._switch_config(ze, self._config_after(best_key))
            z = ze
            dt -= best_t
            if side in ("from_start", "from_end"):
                side = None
            if dt <= 1e-15:
                return z
        return self._advance(z, dt, lv, self._tab, side)   # (never reached in practice) no time lost

    def _locate(self, z0, dt, lv, tab, c0, key, t_max, zb=None):
        """Time in [0, t_max] where contact function ``key`` crosses 0: the end of a bracket narrower
        than 1e-13 s on the violated side, so that the new configuration starts with its own contact
        functions strictly satisfied (no chattering at the switch).

        Newton steps on the function along the exactly propagated state, its rate from one product
        of six rows of A (:meth:`_margin_rate`), started at the root of the cubic through both ends'
        values and rates (:func:`hermite_root`), each step kept in the bracket and at least half the
        tolerance inside it (so that a probe next to a converged end closes the bracket), and taken
        only while it at least halves the last one (else bisection). The search decides on the
        functions' signs alone: the rates only choose where to look."""
        a, fa = 0.0, self._margin_of(z0, c0, key)
        if fa < 0.0:
            return 0.0
        b = t_max
        if zb is None:          # (else: the caller's state at t_max, from the same advance)
            zb = self._advance(z0, b, lv, tab, None)
        fb = self._margin_of(zb, c0 + b, key)
        if fb >= 0.0:
            return t_max
        t = hermite_root(a, fa, self._margin_rate(tab, z0, c0, key), b, fb,
                         self._margin_rate(tab, zb, c0 + b, key))
        last = b - a            # the size of the last Newton step
        for _ in range(60):
            if b - a < _EVENT_TOL_S:
                break
            if not t >= a + _EVENT_PROBE_S:
                t = a + _EVENT_PROBE_S
            if not t <= b - _EVENT_PROBE_S:
                t = b - _EVENT_PROBE_S
            zt = self._advance(z0, t, lv, tab, None)
            ft = self._margin_of(zt, c0 + t, key)
            if ft >= 0.0:
                a, fa = t, ft
            else:
                b, fb = t, ft
            if b - a < _EVENT_TOL_S:
                break
            rt = self._margin_rate(tab, zt, c0 + t, key)
            step = -ft / rt if rt < 0.0 else math.inf
            if a <= t + step <= b and abs(step) <= 0.5 * last:
                t += step
                last = abs(step)
            else:
                t = a + 0.5 * (b - a)
                last = b - a
        return b

    def _margin_rate(self, tab, z, clock, key):
        """The time derivative of contact function ``key`` at state z (``clock`` s after the last
        excitation refresh) along dz/dt = A z, A interpolated at z's angle (the contact functions
        are linear in the state; :func:`contact.contact_margin_rate`)."""
        i, w = self._cell(tab, z[TH])
        y = tab.A[i:i + 2, _DTE_ROWS, :] @ z
        r = (y[0] + w * (y[1] - y[0])).tolist()
        return contact_margin_rate(self.model, self._g, self._config, self._exc, z[U] + z[YP] - z[YG],
                                   z[VU] + z[VYP] - z[VYG], r[0] + r[1] - r[2], r[3] + r[4] - r[5], clock,
                                   key)

    def _tables_for(self, config, direction=None):
        h = self._tab.h if self._tab is not None else self.step_s
        if direction is None:
            direction = self._tab.direction if self._tab is not None else 1
        t = self._get_tables(h, config, direction)
        t.ensure(self._g)
        return t

    def _switch_config(self, z, new, book_as="contact"):
        """Change the contact configuration at state z (in place: the excitation states)."""
        if new == self._config:
            return
        mm = self.model
        before = mm.stored_energy(z, self._K_last) if self.track_energy else 0.0
        if book_as == "contact" and (new == FREE or new == BACK or self._config == FREE
                                     or self._config == BACK):
            self._ring = _RING_STEPS      # an impact or a separation: the modes ring
        self._config = new
        self._tab = self._tables_for(new)
        if len(self._lag) != len(self._tab.stiff_rates):
            self._lag = [0.0] * len(self._tab.stiff_rates)
            self._lag_tau = 0.0
        self._refresh_excitation(z, book=False, fresh=True)
        self._fast_contact = self._exc is None and new == FULL
        if self.track_energy:
            K = self._coeffs_now()[0]
            after = mm.stored_energy(z, K)
            self._K_last = K
            self._energy[8 if book_as == "contact" else 5] += before - after

    def _settle_config(self, z):
        """Pick the configuration consistent with state z (at initialisation): at most 4 changes."""
        for _ in range(4):
            bad = [k for k, v in self._margins(z, 0.0) if v < 0.0]
            if not bad:
                return
            self._switch_config(z, self._config_after(bad[0]))

    def _on_segment_change(self, z, forward):
        """Follow the pairs across a segment boundary: relabel the slots, test newly loadable pairs."""
        mm = self.model
        g = self._g
        g_prev = (g - 1) % mm.n_seg if forward else (g + 1) % mm.n_seg
        cfg = self._config
        new, test = segment_transition(mm, g_prev, g, forward, cfg)
        if new != cfg:
            self._set_tables(new)
        if mm.has_sources or new != cfg:
            self._refresh_excitation(z, fresh=new != cfg)
        if test:
            d0 = z[U] + z[YP] - z[YG]
            dd0 = z[VU] + z[VYP] - z[VYG]
            drop = 0
            for j in test:
                d, dd = d0, dd0
                if self._exc is not None:
                    d += self._exc[j][0]
                    dd += self._exc[j][1]
                if not (d > 0.0 and d + mm.beta * dd >= 0.0):   # this pair is not in contact
                    drop |= 1 << j
            if drop:
                self._set_tables(self._config & ~drop)
                self._refresh_excitation(z, fresh=True)
        self._fast_contact = self._exc is None and self._config == FULL

    def _set_tables(self, config):
        self._config = config
        self._tab = self._tables_for(config)
        if len(self._lag) != len(self._tab.stiff_rates):
            self._lag = [0.0] * len(self._tab.stiff_rates)
            self._lag_tau = 0.0
