"""The mesh model: the state layout, the angle-scheduled coefficients per contact configuration, the
system matrices and the geometric TE excitation per tooth pair.

This module owns everything the integrator needs to know about the physics, as functions of the
pinion angle: which tooth pairs exist where (segments between the stiffness jumps, taken from the
stiffness core's :class:`~gearte_physics.stiffness.PairCurves`), each pair's stiffness, contact point
and friction direction, the tooth pairs' slots per segment (with manufacturing errors also the
tip-corner contacts just off the path), the coefficients of each contact configuration (which
pairs carry load; the configurations and contact functions are :mod:`gearte_physics.contact`), the
linear system ``dz/dt = A(theta, configuration) z`` of the augmented state, the per-pair excitation
(runout, manufacturing errors, a broken tooth's gap, corner clearances) and the static equilibrium. The equations are written out in
:mod:`gearte_physics.dynamics` and ``docs/physics.md``.

Augmented state ``z`` (SI): ``x_p, y_p, x_g, y_g, TE, theta_p, x_p', y_p', x_g', y_g', TE', omega_p``
(12 mechanical states), the held inputs ``T_in, T_load``, the excitation polynomial ``E0, E1, E2``
(refreshed by the simulator), then, only where present, the shaft twists ``a_in = theta_in - theta_p``
and its rate, ``a_out = theta_g - theta_out`` and its rate (a flexible side), and the observer chain
``w``: driven by the bearing forces; with a two-way coupled housing (observer with seat rows) the
bearing seats move with it, each bearing force being ``k (x - s) + c (x' - s')``, otherwise it never
feeds back (block lower-triangular).
"""

from __future__ import annotations

import math

import numpy as np

from .contact import (ALL_DRIVE, BACK, FREE, FULL, S0, S1, SLOTS, CornerTable, GapTable,  # noqa: F401
                      config_after, contact_margins, contact_sign, segment_transition)
from .errors import DivergenceError
from .tip_relief import relief_terms

__all__ = ["MeshModel", "GapTable", "equilibrium_state", "FULL", "S0", "S1", "FREE", "BACK", "SLOTS",
           "N_MECH", "contact_sign", "contact_margins", "config_after", "segment_transition"]

XP, YP, XG, YG, U, TH, VXP, VYP, VXG, VYG, VU, OM, TIN, TLOAD, E0, E1, E2 = range(17)
N_MECH = 12
N_BASE = 17

def _balance_scale(A, s, idx, sweeps: int = 8):
    """Scale factors for the states ``idx`` of ``A`` that balance their rows against their columns
    (Osborne's iteration, in powers of 2) in ``diag(1/s) A diag(s)`` with the other states' scale
    ``s`` held: the chain's states then enter the transition matrices with entries of the order of
    the mechanical ones (a two-way housing couples them both ways)."""
    s = np.array(s, dtype=float)
    ids = np.arange(A.shape[0])[idx]
    absA = np.abs(np.asarray(A, dtype=float))
    for _ in range(sweeps):
        changed = False
        for i in ids:
            col = float(np.sum(absA[:, i] / s) * s[i] - absA[i, i])
            row = float(np.sum(absA[i, :] * s) / s[i] - absA[i, i])
            if col <= 0.0 or row <= 0.0:
                continue
            f = 2.0 ** round(0.5 * math.log2(row / col))
            if f != 1.0:
                s[i] *= f
                changed = True
        if not changed:
            break
    return s[idx]


# =================================================================================================
class MeshModel:
    """The model's coefficient functions of the pinion angle, and the system matrices.

    The revolution is cut into segments between consecutive jumps (pair entry at ``n P``, pair exit
    at ``n P + double_contact_rad``, the broken tooth's gap kink and, with friction, the pitch-point
    crossing). Slot 0 of a segment is the pair of pinion tooth n (entered at ``n P``), slot 1 the pair
    of tooth n-1 (present while ``phi < D``). Within a segment the coefficients are continuous and
    piecewise linear on a node grid; ``coefficients(g, phi, config)`` evaluates them there for a
    contact configuration (which pairs carry load).
    """

    def __init__(self, params):
        self.params = prm = params
        ms = prm.stiffness
        self.Rb1 = Rb1 = float(prm.base_radius_pinion_m)
        self.Rb2 = Rb2 = float(prm.base_radius_gear_m)
        self.loa_length = (Rb1 + Rb2) * math.tan(prm.pressure_angle_rad)
        self.P = P = float(ms.mesh_period_rad)
        self.D = D = float(ms.double_contact_rad)
        ppm = int(ms.points_per_mesh)
        theta = np.asarray(ms.theta_rad, dtype=float)
        self.z1 = z1 = int(round(theta.size / ppm))
        if z1 * ppm != theta.size or not math.isclose(z1 * P, 2 * math.pi, rel_tol=1e-9):
            raise ValueError("stiffness must cover one revolution: theta_rad.size = Z1 * points_per_mesh")
        if not 0 < D < P:
            raise ValueError(f"stiffness.double_contact_rad must be in (0, {P:.6g}) rad, got {D!r}")
        self.dphi = dphi = P / ppm
        kp = np.asarray(ms.k_pair_N_per_m, dtype=float)
        loa = np.asarray(ms.loa_position_m, dtype=float)
        # each tooth's pair from entry (phi = 0) to exit (phi = P + D), discontinuities explicit
        if hasattr(ms, "pair_curves"):
            self.curves = ms.pair_curves()
        else:
            from .stiffness import PairCurves
            self.curves = PairCurves.from_mesh_stiffness(ms)
        j = np.arange(ppm)
        # ---- contact point on the line of action: s = s_A + Rb1 * phi ----
        good = np.isfinite(loa[:ppm, 0])
        self.s_A = float(np.median(loa[:ppm, 0][good] - Rb1 * (j[good] * dphi))) if good.any() else 0.0
        self.s_pitch = float(ms.pitch_point_loa_m)
        self.phi_pitch = (self.s_pitch - self.s_A) / Rb1      # pair age at the pitch point
        # ---- segments ----
        local = {0.0, D}
        self.gap = gap = prm._gap
        if gap is not None:      # the gap's kink (leaving corner / entering corner) is a boundary
            local.add(gap.phi_x)
        tr = prm.tip_relief      # tip relief: where a relief starts (a kink of the pair's error)
        self._relief = None if tr is None else tr.age_terms(Rb1, P, D)
        if tr is not None:
            for a0 in tr.kink_ages_rad(Rb1, P, D):
                fk = a0 % P
                if 0.0 < fk < P and min(abs(fk - x) for x in local | {P}) > 1e-9:
                    local.add(fk)
        if prm.mu > 0:
            fp = self.phi_pitch % P if self.phi_pitch >= P else self.phi_pitch
            if 0.0 < fp < P and min(abs(fp - x) for x in local | {P}) > 1e-9:
                local.add(fp)
        local = sorted(local)
        bounds = local + [P]
        segs = []
        for n in range(z1):
            for a, b in zip(bounds[:-1], bounds[1:]):
                segs.append((n, a, b))
        self.segments = segs                       # (mesh period, phi_a, phi_b)
        self.n_seg = len(segs)
        self.seg_per_period = len(segs) // z1
        broken = set(prm.broken_teeth)
        self.seg_gap = [0] * len(segs)             # 0, or the gap branch (1 leaving, 2 entering corner)
        if gap is not None:
            for g, (n, a, b) in enumerate(segs):
                if n in broken and a >= D - 1e-12:
                    self.seg_gap[g] = 1 if b <= gap.phi_x + 1e-12 else 2
        self.seg_start = [n * P + a for n, a, _ in segs]
        self.seg_end = [n * P + b for n, _, b in segs]
        # slots present per segment: 0 always; 1 in double contact, and with manufacturing errors in
        # single contact too as the leaving pair's tip-corner contact after its exit; 2 (errors only)
        # the entering pair's tip-corner contact before its entry. Not next to a broken tooth (no
        # corner), nor over its stretch (the stiffness core's bridge is that corner contact).
        self.errors = prm.mesh_errors              # pair_errors.ErrorTable or None
        self.extended = ext = self.errors is not None and prm.gear_pair is not None
        self.corner = CornerTable(prm.gear_pair, P + D) if ext else None
        self.seg_slots = []
        for g, (n, a, b) in enumerate(segs):
            e = ext and not self.seg_gap[g]
            ok = [(n - j) % z1 not in broken for j in (0, 1, -1, 2)]     # the slots' pinion teeth
            if 0.5 * (a + b) < D:
                self.seg_slots.append((True, True, e and ok[2], e and ok[3] and ok[1]))
            else:
                self.seg_slots.append((True, e and ok[1], e and ok[2], False))
        self.seg_slot1 = [sl[1] for sl in self.seg_slots]
        self.seg_corner = [0.5 * (a + b) >= D for _n, a, b in segs]   # slot 1 is a corner contact
        # a pair's relief varies over the segment: its share of the excitation q = sum k e / K
        # is far from the step's quadratic polynomial, so the simulator refreshes it in every substep
        self.seg_relief = [self._relief_varies(g) for g in range(len(segs))]
        self.seg_is_entry = [a == 0.0 for _n, a, _b in segs]          # starts where a pair enters
        self.seg_is_exit = [a == D for _n, a, _b in segs]             # starts where slot 1 leaves
        # ---- masses etc. ----
        self.mp, self.mg = prm.mass_pinion_kg, prm.mass_gear_kg
        self.Ip, self.Ig = prm.inertia_pinion_kgm2, prm.inertia_gear_kgm2
        self.kp_, self.kg_ = prm.bearing_stiffness_pinion_N_per_m, prm.bearing_stiffness_gear_N_per_m
        self.cp_, self.cg_ = prm.bearing_damping_pinion_Ns_per_m, prm.bearing_damping_gear_Ns_per_m
        self.mu = prm.mu
        self.me = prm.effective_mass_kg
        ktot = np.asarray(kp.sum(axis=1))
        self.k_mean = float(ktot.mean())
        self.zeta_mesh = float(prm.zeta_mesh)
        self.beta = 2.0 * prm.zeta_mesh * math.sqrt(self.me / self.k_mean)   # c_j = beta * k_j
        self.backlash = float(prm.backlash_m)
        self.has_runout = prm.has_runout
        self._err_coef = None if self.errors is None else np.asarray(self.errors.coef, dtype=float).tolist()
        self._err_n = 0 if self.errors is None else int(self.errors.n_cycles)
        self.has_sources = prm.has_excitation     # runout, gap or errors: refresh the excitation
        self.runout = True                        # the excitation states are always present
        # ---- optional blocks: drive-line torsion, observer chain ----
        n = N_BASE
        self.flex_in = prm.k_shaft_in_Nm_per_rad > 0
        self.flex_out = prm.k_shaft_out_Nm_per_rad > 0
        self.A_IN = self.VA_IN = self.A_OUT = self.VA_OUT = None
        if self.flex_in:
            self.A_IN, self.VA_IN = n, n + 1
            n += 2
        if self.flex_out:
            self.A_OUT, self.VA_OUT = n, n + 1
            n += 2
        self.W0 = n
        self.n_obs = 0 if prm.observer is None else prm.observer[0].shape[0]
        n += self.n_obs
        self.n = n
        # ---- the node grid: per segment, uniform cells no wider than the sample spacing ----
        self.node_phi = []
        self.node_slot = []     # per segment: per slot (k, lam*k, lam*k*s_p, lam*k*s_g) on the nodes
        for g, (n_, a, b) in enumerate(segs):
            m = max(1, int(math.ceil((b - a) / dphi - 1e-9)))
            loc = a + (b - a) * np.arange(m + 1) / m
            self.node_phi.append(loc)
            self.node_slot.append(self._slot_terms(g, loc))
        self.seg_has_k = [tuple(bool(t is not None and np.any(t[0] > 0)) for t in sl) for sl in self.node_slot]
        self._node_coef = {}
        self.node_coef = self.node_coefficients(FULL)
        self._build_matrices()

    # ---------------------------------------------------------------------------------------------
    def _relief_varies(self, g: int) -> bool:
        """True if a nominal drive pair of segment g (slot 0, slot 1 in double contact) is inside a
        tip relief over the segment (its piece at the segment's middle is the polynomial, 0 < x < 1:
        ``tip_relief.relief_terms``). The step kernel's ``relief_varies`` is the same test."""
        if self._relief is None:
            return False
        mid = self.segments[g][1] + 0.5 * (self.seg_end[g] - self.seg_start[g])
        for slot in (0, 1):
            if not self.seg_slots[g][slot] or (slot == 1 and self.seg_corner[g]):
                continue
            for a0, q, _c, _par in self._relief:
                xp = (mid + slot * self.P - a0) * q
                if 0.0 < xp < 1.0:
                    return True
        return False

    def segment_of(self, theta_rad: float) -> int:
        """Index of the segment holding ``theta_rad`` (taken modulo 2 pi; right-continuous)."""
        t = theta_rad % (2 * math.pi)
        n = min(int(t // self.P), self.z1 - 1)
        g = n * self.seg_per_period
        while g + 1 < self.n_seg and self.seg_start[g + 1] <= t:
            g += 1
        return g

    def _slot_terms(self, g, phi):
        """Per slot ``(k, lam k, lam k s_p, lam k s_g)`` at local angles phi of segment g (None where
        absent). ``lam`` is the friction direction (+1 before the pitch point). A tip-corner contact
        (slots 1, 2 in single contact) has the pair's stiffness at its exit / entry and no friction
        (its contact point is off the line of action)."""
        n, a, b = self.segments[g]
        mid = 0.5 * (a + b)
        out = []
        phi = np.asarray(phi, dtype=float)
        for slot in SLOTS:
            if not self.seg_slots[g][slot]:
                out.append(None)
                continue
            if slot >= 2 or (slot == 1 and mid >= self.D):       # tip-corner contact
                tooth = (n - (1, 1, -1, 2)[slot]) % self.z1
                age = 0.0 if slot == 2 else self.P + self.D
                k = np.full_like(phi, float(self.curves.stiffness(tooth, np.array([age]))[0]))
                zr = np.zeros_like(phi)
                out.append((k, zr, zr, zr))
                continue
            age = phi + slot * self.P
            k = self.curves.stiffness((n - slot) % self.z1, age)
            sp = self.s_A + self.Rb1 * age
            lam = 1.0 if self.s_A + self.Rb1 * (mid + slot * self.P) < self.s_pitch else -1.0
            out.append((k, lam * k, lam * k * sp, lam * k * (self.loa_length - sp)))
        return out

    def node_coefficients(self, config: int):
        """Per segment the node values ``(K, Kf, Kfp, Kfg)`` of a contact configuration (cached).

        ``K = sum k_j`` over the loaded pairs, ``Kf = mu sum lambda_j k_j``, ``Kfp``, ``Kfg`` its
        moments about T1 and T2. On the back flank (BACK) every present pair is loaded and friction
        is neglected (its arms are those of the other line of action).
        """
        c = self._node_coef.get(config)
        if c is not None:
            return c
        out = []
        for g, (s0, s1, s2, s3) in enumerate(self.node_slot):
            corner = self.seg_corner[g]
            use0 = config == BACK or bool(config & 1)
            use1 = s1 is not None and ((config == BACK and not corner) or (config != BACK and bool(config & 2)))
            use2 = s2 is not None and config != BACK and bool(config & 4)
            use3 = s3 is not None and config != BACK and bool(config & 8)
            z = np.zeros_like(s0[0])
            K = s0[0] if use0 else z
            Kf, Kfp, Kfg = (s0[1], s0[2], s0[3]) if use0 else (z, z, z)
            if use1:
                K = K + s1[0]
                Kf = Kf + s1[1]
                Kfp = Kfp + s1[2]
                Kfg = Kfg + s1[3]
            if use2:
                K = K + s2[0]
            if use3:
                K = K + s3[0]
            mu = 0.0 if config == BACK else self.mu
            out.append((np.asarray(K, dtype=float), mu * Kf, mu * Kfp, mu * Kfg))
        self._node_coef[config] = out
        return out

    def coefficients(self, g: int, phi_local, config: int = FULL):
        """The model's coefficients ``(K, Kf, Kfp, Kfg)`` at local angle(s) ``phi_local`` (rad from the
        start of segment g's mesh period) for a contact configuration; piecewise linear on the nodes."""
        x = self.node_phi[g]
        return tuple(np.interp(phi_local, x, v) for v in self.node_coefficients(config)[g])

    def pair_stiffness(self, g: int, phi_local):
        """Per-slot stiffness ``(k_slot0, k_slot1, k_slot2)`` (N/m) at local angle(s) in segment g."""
        x = self.node_phi[g]
        k0 = np.interp(phi_local, x, self.node_slot[g][0][0])
        return (k0,) + tuple(np.interp(phi_local, x, t[0]) if t is not None else np.zeros_like(k0)
                             for t in self.node_slot[g][1:])

    def pair_stiffness_slope(self, g: int, phi: float):
        """Per-slot ``(k, dk/dphi)`` (N/m, N/m/rad) at one local angle of segment g (cell slope)."""
        # plain-float copies of the nodes (this runs at every excitation refresh)
        lists = self._slot_k_lists
        if lists is None:
            lists = self._slot_k_lists = [
                (x.tolist(), [None if t is None else t[0].tolist() for t in sl])
                for x, sl in zip(self.node_phi, self.node_slot)]
        x, ks = lists[g]
        m = len(x) - 1
        c = (phi - x[0]) / (x[-1] - x[0]) * m
        i = min(max(int(c), 0), m - 1)
        w = c - i
        dx = x[i + 1] - x[i]
        out = []
        for k in ks:
            if k is None:
                out.append((0.0, 0.0))
                continue
            out.append((k[i] + w * (k[i + 1] - k[i]), (k[i + 1] - k[i]) / dx))
        return out

    _slot_k_lists = None

    # ---------------------------------------------------------------------------------------------
    def _build_matrices(self):
        n = self.n
        prm = self.params
        mp, mg, Ip, Ig, Rb1, Rb2 = self.mp, self.mg, self.Ip, self.Ig, self.Rb1, self.Rb2
        beta = self.beta
        e = np.eye(n)
        A0 = np.zeros((n, n))
        for q, v in ((XP, VXP), (YP, VYP), (XG, VXG), (YG, VYG), (U, VU), (TH, OM)):
            A0[q, v] = 1.0
        # the bearings' reaction on the centres (-F_b / m) is added below, with the bearing forces
        # torque on the pinion body besides the mesh (rp . z) and torque opposing the gear body (rg . z)
        if self.flex_in:
            k, c = prm.k_shaft_in_Nm_per_rad, prm.c_shaft_in_Nms_per_rad
            rp = k * e[self.A_IN] + c * e[self.VA_IN]
        else:
            rp = e[TIN]
        if self.flex_out:
            k, c = prm.k_shaft_out_Nm_per_rad, prm.c_shaft_out_Nms_per_rad
            rg = k * e[self.A_OUT] + c * e[self.VA_OUT]
        else:
            rg = e[TLOAD]
        # theta_p'' = rp/Ip ; theta_g'' = -rg/Ig ; u'' = Rb1 theta_p'' - Rb2 theta_g''
        A0[OM] += rp / Ip
        A0[VU] += Rb1 * rp / Ip + Rb2 * rg / Ig
        A0[E0, E1] = 1.0
        A0[E1, E2] = 1.0
        gK = np.zeros(n)            # response to F (total mesh force)
        gK[VYP] = -1.0 / mp; gK[VYG] = 1.0 / mg
        gK[OM] = -Rb1 / Ip
        gK[VU] = -Rb1 * Rb1 / Ip - Rb2 * Rb2 / Ig
        gf = np.zeros(n)            # response to sum Ff
        gf[VXP] = 1.0 / mp; gf[VXG] = -1.0 / mg
        gfp = np.zeros(n)           # response to sum Ff s_p
        gfp[OM] = 1.0 / Ip; gfp[VU] = Rb1 / Ip
        gfg = np.zeros(n)           # response to sum Ff s_g
        gfg[VU] = Rb2 / Ig
        if self.flex_in:            # a_in'' = theta_in'' - theta_p''
            Jin = prm.inertia_shaft_in_kgm2
            A0[self.A_IN, self.VA_IN] = 1.0
            A0[self.VA_IN] += e[TIN] / Jin - rp / Jin - rp / Ip
            gK[self.VA_IN] = Rb1 / Ip
            gfp[self.VA_IN] = -1.0 / Ip
        if self.flex_out:           # a_out'' = theta_g'' - theta_out''
            Jout = prm.inertia_shaft_out_kgm2
            A0[self.A_OUT, self.VA_OUT] = 1.0
            A0[self.VA_OUT] += -rg / Ig - rg / Jout + e[TLOAD] / Jout
            gK[self.VA_OUT] = Rb2 / Ig
            gfg[self.VA_OUT] = -1.0 / Ig
        # bearing forces on the housing (N): F_bx_p, F_by_p, F_bx_g, F_by_g = Cb z
        Cb = np.zeros((4, n))
        Cb[0, XP], Cb[0, VXP] = self.kp_, self.cp_
        Cb[1, YP], Cb[1, VYP] = self.kp_, self.cp_
        Cb[2, XG], Cb[2, VXG] = self.kg_, self.cg_
        Cb[3, YG], Cb[3, VYG] = self.kg_, self.cg_
        # two-way housing: each bearing spans centre -> seat, the seat moving with the chain's states
        # (s = S_d w, s' = S_v w): F_b = k (x - s) + c (x' - s')
        wo = slice(self.W0, self.W0 + self.n_obs)
        self.two_way = self.n_obs > 0 and len(prm.observer) == 6
        self.seat_rows = np.zeros((8, n))          # seat displacement (rows 0-3) and velocity (4-7)
        if self.two_way:
            S = prm.observer[3]
            self.seat_rows[:, wo] = S
            for i, (k, c) in enumerate(((self.kp_, self.cp_), (self.kp_, self.cp_),
                                        (self.kg_, self.cg_), (self.kg_, self.cg_))):
                Cb[i, wo] = -(k * S[i] + c * S[4 + i])
        self.C_bearing = Cb
        A0[VXP] -= Cb[0] / mp
        A0[VYP] -= Cb[1] / mp
        A0[VXG] -= Cb[2] / mg
        A0[VYG] -= Cb[3] / mg
        if self.n_obs:
            Ah, Bh, Ch = prm.observer[:3]
            # Bh @ Cb through the kernel's library where loaded (sums in order over the 4 forces, as the
            # native build's mesh_model.c), else numpy
            from . import kernel
            A0[wo] += np.array([kernel.rows_times(Cb.T, None, b) for b in Bh]) if kernel.LIB is not None else Bh @ Cb
            A0[wo, wo] += Ah
            self.C_obs = np.zeros((Ch.shape[0], n))
            self.C_obs[:, wo] = Ch
        # mesh deflection and its rate as row vectors (E0, E1: the excitation)
        m = np.zeros(n); md = np.zeros(n)
        m[U] = 1.0; m[YP] = 1.0; m[YG] = -1.0; m[E0] = 1.0
        md[VU] = 1.0; md[VYP] = 1.0; md[VYG] = -1.0; md[E1] = 1.0
        w = m + beta * md           # F = K * (w . z)
        self.m_row, self.md_row, self.w_row = m, md, w
        self.A0 = A0
        self.AK = np.outer(gK, w)
        self.Af = np.outer(gf, w)
        self.Afp = np.outer(gfp, w)
        self.Afg = np.outer(gfg, w)
        # state scaling for well-conditioned expm (physical magnitudes)
        Om = math.sqrt(self.k_mean / self.me)
        x0 = 1e-6
        s = np.ones(n)
        s[[XP, YP, XG, YG, U]] = x0
        s[TH] = x0 / Rb1
        s[[VXP, VYP, VXG, VYG, VU]] = x0 * Om
        s[OM] = x0 * Om / Rb1
        s[TIN] = self.k_mean * x0 * Rb1
        s[TLOAD] = self.k_mean * x0 * Rb2
        s[E0] = x0; s[E1] = x0 * Om; s[E2] = x0 * Om * Om
        for a, v in ((self.A_IN, self.VA_IN), (self.A_OUT, self.VA_OUT)):
            if a is not None:
                s[a] = x0 / Rb1
                s[v] = x0 * Om / Rb1
        if self.n_obs:             # the chain's states: balanced against the fixed mechanical scale
            s[wo] = _balance_scale(A0 + self.k_mean * np.outer(gK, w), s, wo)
        self.scale = s
        # energy quadratic forms (power = z^T Q z), symmetric
        def sym(M):
            return 0.5 * (M + M.T)
        og = np.zeros(n); og[OM] = Rb1 / Rb2; og[VU] = -1.0 / Rb2      # omega_g row
        self.og_row = og
        w_in = e[OM] + (e[self.VA_IN] if self.flex_in else 0.0)        # shaft-end speeds
        w_out = og - (e[self.VA_OUT] if self.flex_out else 0.0)
        self.w_in_row, self.w_out_row = w_in, w_out
        self.Q_in = sym(np.outer(e[TIN], w_in))
        self.Q_out = sym(np.outer(e[TLOAD], w_out))
        # the bearings' deflections (centre - seat) and rates as rows; their dampers' power
        kc = ((self.kp_, self.cp_), (self.kp_, self.cp_), (self.kg_, self.cg_), (self.kg_, self.cg_))
        self.bearing_k = np.array([k for k, _c in kc])
        self.bearing_defl_rows = np.array([e[q] for q in (XP, YP, XG, YG)]) - self.seat_rows[:4]
        rate = np.array([e[q] for q in (VXP, VYP, VXG, VYG)]) - self.seat_rows[4:]
        self.Q_bear = sum(c * np.outer(r, r) for (_k, c), r in zip(kc, rate))
        Qh = np.zeros((n, n))
        self.M_housing = np.zeros((n, n))
        if self.two_way:          # the housing modes' damping and stored energy (observer forms)
            Qh[wo, wo] = prm.observer[5]
            self.M_housing[wo, wo] = prm.observer[4]
        self.Q_housing = Qh
        Qs = np.zeros((n, n))
        if self.flex_in:
            Qs[self.VA_IN, self.VA_IN] = prm.c_shaft_in_Nms_per_rad
        if self.flex_out:
            Qs[self.VA_OUT, self.VA_OUT] = prm.c_shaft_out_Nms_per_rad
        self.Q_shaft = Qs
        self.Q_mesh_unit = np.outer(md, md) * beta           # times K
        vs = e[VXP] - e[VXG]
        self.Q_fric_f = sym(np.outer(w, vs))                 # times Kf
        self.Q_fric_p = sym(np.outer(w, e[OM]))              # times Kfp
        self.Q_fric_g = sym(np.outer(w, -og))                # times Kfg
        self.Q_exc_unit = sym(np.outer(w, e[E1]))            # times K

    def matrices(self, K, Kf, Kfp, Kfg):
        """System matrices ``A`` (shape (..., n, n)) for coefficient arrays."""
        K = np.asarray(K, dtype=float)[..., None, None]
        return (self.A0 + K * self.AK + np.asarray(Kf)[..., None, None] * self.Af
                + np.asarray(Kfp)[..., None, None] * self.Afp + np.asarray(Kfg)[..., None, None] * self.Afg)

    def stored_energy(self, z, K):
        """Kinetic + bearing + shaft + mesh strain energy (J) of augmented state z, loaded stiffness K,
        with a two-way coupled housing its modes' energy too (the bearings' strain is that of
        centre minus seat)."""
        z = np.asarray(z, dtype=float)
        og = float(self.og_row @ z)
        ke = 0.5 * (self.mp * (z[VXP] ** 2 + z[VYP] ** 2) + self.mg * (z[VXG] ** 2 + z[VYG] ** 2)
                    + self.Ip * z[OM] ** 2 + self.Ig * og ** 2)
        d = self.bearing_defl_rows @ z
        pe = 0.5 * float(self.bearing_k @ (d * d))
        if self.two_way:
            pe += 0.5 * float(z @ self.M_housing @ z)      # the housing modes' kinetic + strain energy
        prm = self.params
        if self.flex_in:
            ke += 0.5 * prm.inertia_shaft_in_kgm2 * float(self.w_in_row @ z) ** 2
            pe += 0.5 * prm.k_shaft_in_Nm_per_rad * z[self.A_IN] ** 2
        if self.flex_out:
            ke += 0.5 * prm.inertia_shaft_out_kgm2 * float(self.w_out_row @ z) ** 2
            pe += 0.5 * prm.k_shaft_out_Nm_per_rad * z[self.A_OUT] ** 2
        dm = float(self.m_row @ z)
        return ke + pe + 0.5 * K * dm * dm

    # ---- the geometric excitation per pair -----------------------------------------------------
    def runout_terms(self, theta_p, omega_p, theta_g, omega_g):
        """``(e, de/dt, d2e/dt2)`` of the runout alone (zeros without runout)."""
        if not self.has_runout:
            return 0.0, 0.0, 0.0
        prm = self.params
        ap = theta_p + prm.runout_phase_pinion_rad
        ag = theta_g + prm.runout_phase_gear_rad
        ep, eg = prm.runout_pinion_m, prm.runout_gear_m
        sp, cp, sg, cg = math.sin(ap), math.cos(ap), math.sin(ag), math.cos(ag)
        return (ep * sp + eg * sg, ep * cp * omega_p + eg * cg * omega_g,
                -ep * sp * omega_p ** 2 - eg * sg * omega_g ** 2)

    def gap_terms(self, segment, theta_p):
        """``(g, dg/dtheta_p, d2g/dtheta_p2)`` of the broken-tooth gap in model segment ``segment`` at
        pinion angle ``theta_p``, or None where the segment has no gap."""
        br = self.seg_gap[segment]
        if not br:
            return None
        n, a, _b = self.segments[segment]
        phi = (theta_p - n * self.P - a + math.pi) % (2.0 * math.pi) - math.pi + a
        return self.gap.local(br, phi)

    def local_angle(self, g, theta_p):
        """Pinion angle from the start of segment g's mesh period, unwrapped next to the segment."""
        n, a, _b = self.segments[g]
        return (theta_p - n * self.P - a + math.pi) % (2.0 * math.pi) - math.pi + a

    def slot_excitation(self, g, cycle, theta_p, omega_p, alpha_p, theta_g, omega_g):
        """Per slot the drive-flank excitation ``(e, e', e'')`` (time derivatives) and the back-flank
        one (no gap; nominal pairs only), as lists ``[slot0, slot1, slot2]`` (None where absent).

        ``e_j`` = runout + the pair's manufacturing error (``mesh_errors``, a
        :class:`gearte_physics.pair_errors.ErrorTable`: cubic in the cycle's local angle per cycle
        and slot; the entering pair's is the next cycle's slot 0, extrapolated before its entry)
        - the broken tooth's gap (slot 0 over its stretch) - the tip-corner gap of a corner contact
        (slot 1 after its exit: the leaving corner, slot 2 before its entry: the entering corner)
        - the tip relief's separation at the pair's age (drive flank; over a gap the gap has it).
        Slot 3 is the pair of the cycle before the previous one after its exit (leaving corner).
        ``cycle`` counts mesh periods from theta = 0 (it selects the gear tooth in the hunting period).
        """
        r0, r1, r2 = self.runout_terms(theta_p, omega_p, theta_g, omega_g)
        phi = self.local_angle(g, theta_p)
        drive, back = [], []
        present = self.seg_slots[g]
        corner = self.seg_corner[g]
        ec = self._err_coef
        n_err = self._err_n
        P = self.P
        rel = self._relief
        # the segment's middle (local angle): it picks the relief's pieces (tip_relief.relief_terms)
        mid = self.segments[g][1] + 0.5 * (self.seg_end[g] - self.seg_start[g])
        for slot in SLOTS:
            if not present[slot]:
                drive.append(None)
                back.append(None)
                continue
            e0, e1, e2 = r0, r1, r2
            if ec is not None:     # ErrorTable: cubic in u = phi per cycle and slot
                if slot == 2:        # the next cycle's pair before it enters
                    a0, a1, a2, a3 = ec[(cycle + 1) % n_err][0]
                    u = phi - P
                elif slot == 3:      # the previous cycle's slot 1 after its exit
                    a0, a1, a2, a3 = ec[(cycle - 1) % n_err][1]
                    u = phi + P
                else:
                    a0, a1, a2, a3 = ec[cycle % n_err][slot]
                    u = phi
                e0 += a0 + u * (a1 + u * (a2 + u * a3))
                de = a1 + u * (2.0 * a2 + 3.0 * a3 * u)
                e1 += de * omega_p
                e2 += (2.0 * a2 + 6.0 * a3 * u) * omega_p * omega_p + de * alpha_p
            nominal = slot == 0 or (slot == 1 and not corner)
            back.append((e0, e1, e2) if nominal else None)
            if rel is not None and not (slot == 0 and self.seg_gap[g]):
                off = (0.0, P, -P, P + P)[slot]     # the piece of the segment's interior (mid)
                q0, q1, q2 = relief_terms(phi + off, rel, mid + off)
                e0 -= q0
                e1 -= q1 * omega_p
                e2 -= q2 * omega_p * omega_p + q1 * alpha_p
            gt = None
            if slot == 0 and self.seg_gap[g]:
                gt = self.gap_terms(g, theta_p)
            elif slot == 2:                      # entering corner, d = P - phi before the entry
                c0, c1, c2 = self.corner.at("enter", self.P - phi)
                gt = (c0, -c1, c2)
            elif not nominal:                    # leaving corner, d after the exit
                c0, c1, c2 = self.corner.at("leave", phi - self.D + (self.P if slot == 3 else 0.0))
                gt = (c0, c1, c2)
            if gt is not None:
                g0, g1, g2 = gt
                e0 -= g0
                e1 -= g1 * omega_p
                e2 -= g2 * omega_p * omega_p + g1 * alpha_p
            drive.append((e0, e1, e2))
        return drive, back

    def excitation_state(self, g, config, theta_p, omega_p, drive, back, ks=None):
        """``(E0, E1, E2)`` for the loaded pairs of ``config``: ``E0 + beta E1`` follows
        ``q = sum_j k_j (e_j + beta e_j') / K`` to second order in time, so that the total mesh force
        ``K (w . z) = sum_j k_j (delta_j + beta delta_j')`` holds with each pair's own deflection.

        Back flank: ``e_j`` of the back flank plus the backlash. Free flight: zeros. ``ks``: the
        slots' :meth:`pair_stiffness_slope` at theta_p, if the caller has it.
        """
        if config == FREE:
            return 0.0, 0.0, 0.0
        if ks is None:
            ks = self.pair_stiffness_slope(g, self.local_angle(g, theta_p))
        X = X1 = X2 = K = K1 = 0.0
        beta = self.beta
        b = self.backlash
        for slot in SLOTS:
            if config == BACK:
                ex = back[slot]
                if ex is None:
                    continue
                ex = (ex[0] + b, ex[1], ex[2])
            else:
                if not config & (1 << slot) or drive[slot] is None:
                    continue
                ex = drive[slot]
            k, dk = ks[slot]
            dk *= omega_p
            X += k * (ex[0] + beta * ex[1])
            X1 += dk * (ex[0] + beta * ex[1]) + k * (ex[1] + beta * ex[2])
            X2 += 2.0 * dk * (ex[1] + beta * ex[2]) + k * ex[2]
            K += k
            K1 += dk
        if K <= 0.0:
            return 0.0, 0.0, 0.0
        q0 = X / K
        q1 = (X1 - q0 * K1) / K
        q2 = (X2 - 2.0 * q1 * K1) / K
        e1 = q1 - beta * q2
        return q0 - beta * e1, e1, q2


def equilibrium_state(params, omega_in_rad_s: float, tau_in_Nm: float, tau_load_Nm: float,
                      theta_in_rad: float = 0.0, config: int = FULL) -> np.ndarray:
    """Augmented state in static equilibrium for the given inputs, rotating at ``omega_in_rad_s``.

    The elastic coordinates (centre displacements, TE, shaft twists) are set so that their
    accelerations vanish with all deflection rates zero; with unbalanced torques every body then
    accelerates together without exciting the mesh. The observer chain starts at its steady state.
    ``theta_in_rad`` (default 0: pinion tooth 0 enters contact); ``config`` the contact configuration.
    """
    for name, v in (("omega_in_rad_s", omega_in_rad_s), ("tau_in_Nm", tau_in_Nm),
                    ("tau_load_Nm", tau_load_Nm), ("theta_in_rad", theta_in_rad)):
        if not math.isfinite(v):
            raise DivergenceError(f"{name} must be finite, got {v!r}")
    mm = params.model
    g = mm.segment_of(theta_in_rad)
    n_p = mm.segments[g][0]
    phi = (theta_in_rad % (2 * math.pi)) - n_p * mm.P
    K, Kf, Kfp, Kfg = (float(c) for c in mm.coefficients(g, phi, config))
    if omega_in_rad_s < 0:       # friction follows the sliding direction
        Kf, Kfp, Kfg = -Kf, -Kfp, -Kfg
    A = mm.matrices(K, Kf, Kfp, Kfg)
    z = np.zeros(mm.n)
    z[TH] = theta_in_rad
    z[OM] = omega_in_rad_s
    z[TIN] = tau_in_Nm
    z[TLOAD] = tau_load_Nm
    if mm.has_sources or (config == BACK and mm.backlash):
        om_g = omega_in_rad_s * mm.Rb1 / mm.Rb2
        drive, back = mm.slot_excitation(g, int(theta_in_rad // mm.P), theta_in_rad, omega_in_rad_s, 0.0,
                                         theta_in_rad * mm.Rb1 / mm.Rb2, om_g)
        z[E0], z[E1], z[E2] = mm.excitation_state(g, config, theta_in_rad, omega_in_rad_s, drive, back)
    el = [XP, YP, XG, YG, U]
    acc = [VXP, VYP, VXG, VYG, VU]
    for a, v in ((mm.A_IN, mm.VA_IN), (mm.A_OUT, mm.VA_OUT)):
        if a is not None:
            el.append(a)
            acc.append(v)
    if mm.two_way:     # the housing's static deflection and the centres' are one system
        obs = list(range(mm.W0, mm.W0 + mm.n_obs))
        acc, el = acc + obs, el + obs
    # the products and the solve through the kernel's library where loaded (linsolve.c, the native
    # build's: the same start state to the bit), else numpy
    from . import kernel
    rhs = -kernel.rows_times(A, acc, z)
    sol = np.linalg.lstsq(A[np.ix_(acc, el)], rhs, rcond=None)[0] if K == 0.0 else \
        kernel.solve(A[np.ix_(acc, el)], rhs)
    z[el] = sol
    z[TH] = theta_in_rad
    if mm.n_obs and not mm.two_way:
        Ah, Bh, _ = params.observer[:3]
        u = kernel.rows_times(mm.C_bearing, None, z)
        try:
            z[mm.W0:mm.W0 + mm.n_obs] = -kernel.solve(Ah, kernel.rows_times(Bh, None, u))
        except np.linalg.LinAlgError:
            pass
    return z
