"""6-DOF spur gear-pair dynamics (docs/physics.md §5, §8) with an exact piecewise discretisation.

This module owns the public simulator, :class:`GearPairSimulator` (lifecycle, the per-step fast path,
state save/restore, outputs), and re-exports the public names of the package's dynamics:
:class:`GearPairParameters` (:mod:`gearte_physics.mesh_params`), :class:`MeshModel`,
:class:`GapTable`, :func:`equilibrium_state` (:mod:`gearte_physics.mesh_model`), ``ENERGY_NAMES``
(:mod:`gearte_physics.energy`). The careful stepping (jumps, contact events) is
:mod:`gearte_physics.stepping`, the transition tables :mod:`gearte_physics.exact_step`, the compiled
kernel that runs :meth:`GearPairSimulator.step` and ``output_values`` when available (and its
plumbing, :class:`~gearte_physics.kernel.KernelDriver`) :mod:`gearte_physics.kernel`.

The model
---------
Generalised coordinates (all SI): pinion and gear centre displacements ``x_p, y_p, x_g, y_g`` (m;
``y`` along the line of action, ``x`` normal to it, pointing from the line of action towards the
pinion centre), the gear BODY rotations ``theta_p``, ``theta_g`` (rad, each positive in its own
direction of rotation when the pinion drives), with a flexible drive line the shaft-end rotations
``theta_in``, ``theta_out`` (else the shaft ends are the bodies), and their rates.

    TE  = Rb1 theta_p - Rb2 theta_g           (m, positive = teeth compressed)
    DTE = TE + y_p - y_g                      (m, along the line of action)
    TE_angle = TE / Rb2                       (rad, angular TE at the output (gear) body)
    delta_j = DTE + e_j(t)                    (compression of tooth pair j; e_j its geometric error:
                                               runout + manufacturing error - broken-tooth gap)

Mesh force, per pair j (the two slots of the stiffness core's per-pair curves), unilateral:

    F_j = k_j(theta_p) (delta_j + beta delta_j')  while pair j is loaded, else 0
    loaded -> unloaded when F_j reaches 0 (damping included); unloaded -> loaded when delta_j > 0 and
    delta_j + beta delta_j' > 0.  Back flank (backlash b along the line of action): the same with
    delta_b = -(DTE + e) - b, F = -sum_j k_j (delta_b + beta delta_b')  (< 0), no friction.
    F = sum_j F_j;  F > 0 drive flank, < 0 back flank, 0 in flight (``contact`` 1 / -1 / 0).
    Ff_j = lambda_j mu F_j along x,  lambda_j = +1 before the pitch point, -1 after it
    c_j  = beta k_j,  beta = 2 zeta sqrt(m_e / kbar)   (stiffness-proportional mesh damping)
    m_e  = Ip Ig / (Ip Rb2^2 + Ig Rb1^2),  kbar = mean total mesh stiffness over the revolution

    mp x_p'' + cp x_p' + kp x_p = + sum Ff_j         mg x_g'' + cg x_g' + kg x_g = - sum Ff_j
    mp y_p'' + cp y_p' + kp y_p = - F                mg y_g'' + cg y_g' + kg y_g = + F
    Ip theta_p'' = T_p - Rb1 F + sum Ff_j s_p,j      Ig theta_g'' = Rb2 F - T_g - sum Ff_j s_g,j
    rigid drive line:    T_p = T_in,  T_g = T_load
    flexible drive line: T_p = k_in (theta_in - theta_p) + c_in (..)',  J_in theta_in'' = T_in - T_p
                         T_g = k_out (theta_g - theta_out) + c_out (..)', J_out theta_out'' = T_g - T_load

``s_p,j`` (``s_g,j``) is the distance of pair j's contact point from T1 (T2) along the line of action;
``lambda`` follows the rolling kinematics and flips with the rotation direction (friction power
``-mu F |v_s|``). ``k_j`` is piecewise linear in the pinion angle between the stiffness core's samples
(:class:`gearte_physics.stiffness.PairCurves`, discontinuities explicit: pair entry, pair exit, a
broken tooth's stretch). Bearing forces on the housing: ``F_bx_p = kp (x_p - s_xp) + cp (x_p' - s_xp')``
etc., ``s`` the bearing seat's displacement (0 on a rigid housing; with the two-way coupled housing
chain the seats move with its modes, and the housing feels these forces).

Runout ``e = e_p sin(theta_p + phi_p) + e_g sin(theta_g + phi_g)`` and manufacturing errors
(``mesh_errors``, per pair as a function of its age and the mesh cycle in the hunting period) enter
each pair's ``e_j``; a broken tooth's tip-corner gap ``g(theta_p)`` (the neighbours' corners must
close it: :class:`GapTable`) enters its bridged slot as ``e_0 = -g``. Where the gap opens the pair
releases (free flight, then impact) instead of pulling.

The integrator
--------------
The state is augmented with the inputs (held over a step) and an excitation polynomial
``E0 + E1 t + E2 t^2/2`` refreshed from the shaft angles every step (with errors, runout or a gap),
chosen so that ``K (DTE + E0 + beta (DTE' + E1))`` is ``sum_j F_j`` of the loaded pairs to second order
in time; an optional observer chain driven by the bearing forces (``dw/dt = A_h w + B_h u``) is
appended (block lower-triangular for a one-way chain; a two-way housing moves the bearing seats, so
its block feeds back): ``dz/dt = A(theta_p, configuration) z``. The coefficients are
piecewise linear in angle on a node grid per segment between jumps. For each contact configuration
(which pairs carry load), transition matrices ``expm(A tau)``, ``tau = h/2 ... h/64`` are tabulated at
every node (:mod:`gearte_physics.exact_step`) and interpolated linearly. A step is one 4th-order
commutator-free Magnus step, ``exp(h/2 A(t + 5h/6)) exp(h/2 A(t + h/6))``. A step that would cross a
jump is split exactly there, and a piece in which a contact function changes sign is split at its
root (:mod:`gearte_physics.stepping`); the rest runs on the new configuration's tables, so impacts
are located, not smeared. Where the system has real modes far faster than the step (overdamped
bearings), :meth:`GearPairSimulator.outputs` moves them to the slow manifold for the accelerations.

Example
-------
>>> from gearte_physics.presets import get_preset
>>> from gearte_physics.faults import parse_fault
>>> p = get_preset("table2")
>>> params = GearPairParameters.from_preset(p, parse_fault("healthy"), points_per_mesh=40)
>>> sim = GearPairSimulator(params, step_s=1e-4)
>>> sim.initialise(omega_in_rad_s=62.83, tau_in_Nm=10.0, tau_load_Nm=10.0 * 48 / 19)
>>> for _ in range(10):
...     sim.step(10.0, 10.0 * 48 / 19, 1e-4)
>>> out = sim.outputs()
>>> round(out["DTE"] * 1e6, 2), out["contact"]   # um: mesh deflection; drive flank
(1.12, 1.0)
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel as _kernel
from .energy import ENERGY_NAMES, EnergyBook
from .errors import DivergenceError, StateError
from .exact_step import (BUILD_LOCK, TABLE_CACHE, Tables, expm_batch,  # noqa: F401  (expm_batch: public)
                         check_stiff_modes, tables_key)
from .mesh_model import (BACK, E0, E1, E2, FREE, FULL, N_MECH, OM, S0, S1, TH, TIN, TLOAD, U, VU,  # noqa: F401
                         VXG, VXP, VYG, VYP, XG, XP, YG, YP, GapTable, MeshModel, contact_sign,
                         equilibrium_state)
from .mesh_params import OVERRIDE_NAMES, GearPairParameters  # noqa: F401
from .stepping import _RING_STEPS, Stepper

__all__ = [
    "GearPairParameters", "GearPairSimulator", "OUTPUT_NAMES", "ENERGY_NAMES", "MeshModel", "GapTable",
    "equilibrium_state",
]

OUTPUT_NAMES = ("omega_in", "omega_out", "theta_in", "theta_out", "TE", "DTE", "TE_angle",
                "x_p", "y_p", "x_g", "y_g", "ax_p", "ay_p", "ax_g", "ay_g", "k_mesh", "F_mesh",
                "contact", "theta_p", "theta_g", "omega_p", "omega_g",
                "F_bx_p", "F_by_p", "F_bx_g", "F_by_g", "a_housing")

_OMEGA_LIMIT = 1e4           # rad/s (~95,000 rpm): beyond it the state is declared diverged
#: |theta_p| (rad) beyond which the state is out of the model range (1.6e8 revolutions: 185 days
#: at 600 rpm). There the angle's resolution is 1.2e-7 rad (4e-7 of a table2 mesh period) and the
#: segment lookup theta - base still has 9 digits; the cycle count stays far inside int64.
THETA_LIMIT_RAD = 1e9
_DISPLACEMENT_LIMIT_M = 1.0  # |centre displacement|, |TE| a restored state may hold (no gear pair moves 1 m)
_MAX_STEP_S = 1e-2           # the largest step the simulator takes (s)
#: names of get_state()'s scalars after the augmented state (the "head")
HEAD_NAMES = ("segment", "segment base", "K_last", "time", "lag_tau", "configuration", "clock",
              "excitation flag", "direction", "ring")
_GAP_LEVEL = 3               # substeps h/2**3 over a broken tooth's gap (excitation refreshed per substep)
_CONTACT_LEVEL = 2           # substeps h/2**2 while a present pair is unloaded (free flight, corners)
_HEAD = len(HEAD_NAMES)      # scalars at the head of get_state()'s tail
_STATE_NAMES = ("x_p", "y_p", "x_g", "y_g", "TE (u)", "theta_p", "vx_p", "vy_p", "vx_g", "vy_g", "TE rate",
                "omega_p", "tau_in", "tau_load", "E0", "E1", "E2")


class GearPairSimulator(_kernel.KernelDriver, Stepper, EnergyBook):
    """Fixed-step simulator of the gear pair (see the module docstring for model and method).

    Parameters
    ----------
    params : GearPairParameters
    step_s : float
        Communication step h (s) the tables are built for (default 1e-4); :meth:`step` accepts other
        step sizes and builds (and caches) tables for them on first use.
    max_substep_angle_rad : float
        Largest pinion rotation per substep (default 0.02 rad); the substep is h/2**l with the
        smallest l meeting it (at most h/8).
    track_energy : bool
        Accumulate the energy integrals exactly per substep (Van Loan; slow, for tests). Runs the
        Python path.
    use_kernel : bool or None
        Run the fast path of :meth:`step` and :meth:`output_values` in the compiled kernel
        (:mod:`gearte_physics.kernel`). None (default): when it is available (not disabled by
        ``GEARTE_KERNEL=0``, not stale) and ``track_energy`` is off; False: always the Python path;
        True: as None, but raise RuntimeError if the kernel is unavailable.

    Raises :class:`~gearte_physics.errors.StiffModesError` (a ValueError naming the bearing damping and
    stiffness, the masses, zeta_mesh and the step) where real modes faster than 5/h cannot be projected onto their
    slow manifold in some contact configuration the model can meet (e.g. equal pinion and gear masses
    of 1 g on 1e7 N s/m bearings: degenerate modes at -1e10 1/s); the accelerations would be wrong.
    """

    def __init__(self, params: GearPairParameters, step_s: float = 1e-4, *,
                 max_substep_angle_rad: float = 0.02, track_energy: bool = False,
                 use_kernel: bool | None = None):
        if not isinstance(params, GearPairParameters):
            raise TypeError("params must be a GearPairParameters")
        if not (math.isfinite(step_s) and 0 < step_s <= _MAX_STEP_S):
            raise ValueError(f"step_s must be in (0, {_MAX_STEP_S:g}] s, got {step_s!r}")
        if not (math.isfinite(max_substep_angle_rad) and max_substep_angle_rad > 0):
            raise ValueError(f"max_substep_angle_rad must be > 0 rad, got {max_substep_angle_rad!r}")
        self._kz = None           # the compiled kernel's state buffer (None: the Python path)
        self.params = params
        self.model = mm = params.model
        self.step_s = float(step_s)
        self.max_substep_angle = float(max_substep_angle_rad)
        self.track_energy = bool(track_energy)
        # transition tables live in the process-wide cache (exact_step.TABLE_CACHE, bounded in bytes),
        # keyed by what they depend on: every simulator whose model would build the same tables
        # (fmi2Reset, rollback, repeated runs, other specimens) shares them
        self._tab = None
        self._config = FULL
        self._g = 0
        self._tab = self._get_tables(self.step_s, FULL, 1)
        # real modes faster than 5/h that cannot be projected (the accelerations would be wrong): refused
        # now for every contact configuration, not at the first table a run builds (StiffModesError)
        with BUILD_LOCK:
            check_stiff_modes(mm, self.step_s)
        self._n = mm.n
        self._z = None
        self._g = 0
        self._base = 0.0          # 2 pi * revolutions of the current segment
        self._energy = np.zeros(len(ENERGY_NAMES))
        self._K_last = 0.0
        self._time = 0.0
        self._clock = 0.0         # time since the excitation was last refreshed (s)
        self._exc = None          # per-pair excitation polynomials of the contact functions
        self._fast_contact = True
        self._ring = 0            # steps left with short substeps after an impact or a separation
        self._lag = [0.0] * len(self._tab.stiff_rates)
        self._lag_tau = 0.0
        self._ssa = mm.seg_start
        self._sse = mm.seg_end
        self._two_pi = 2.0 * math.pi
        self._sources = mm.has_sources          # refresh the excitation every step
        self._gap_seg = mm.seg_gap if mm.gap is not None else None   # ... and per substep over a gap
        self._obs = mm.C_obs[0] if mm.n_obs else None
        # per segment the bits of the nominal pairs (on the path of contact, with stiffness); the back
        # flank has none of them set
        self._nominal = [(1 if hk[0] else 0) | (2 if (sl[1] and not cn and hk[1]) else 0)
                         for sl, cn, hk in zip(mm.seg_slots, mm.seg_corner, mm.seg_has_k)]
        self._init_kernel(use_kernel, len(OUTPUT_NAMES), _OMEGA_LIMIT, THETA_LIMIT_RAD)

    # ---- tables ------------------------------------------------------------------------------
    def _get_tables(self, h, config=None, direction=1):
        with BUILD_LOCK:          # the cache and its tables are shared with other simulators
            config = self._config if config is None else config
            t = TABLE_CACHE.get(self.model, h, config, direction)
            t.ensure(self._g)
            if self._kz is not None:
                self._kregister(t)      # the kernel's careful path may switch to it
            return t

    # ---- lifecycle ---------------------------------------------------------------------------
    def initialise(self, omega_in_rad_s: float, tau_in_Nm: float, tau_load_Nm: float, *,
                   te_offset_m: float = 0.0, te_rate_m_s: float = 0.0) -> None:
        """Start at theta_in = 0 in static equilibrium for the inputs, rotating at omega_in_rad_s.

        ``te_offset_m`` / ``te_rate_m_s`` (default 0) then shift TE and its rate (the gear body
        turned back by ``te_offset_m / Rb2``), e.g. to start inside the backlash; the contact
        configuration is chosen to fit the resulting state.
        """
        self._g = self.model.segment_of(0.0)
        self._base = 0.0
        self._time = 0.0
        cfg, tried = FULL, set()
        for _ in range(6):   # the equilibrium of the configuration that fits it (errors may unload pairs)
            tried.add(cfg)
            z = equilibrium_state(self.params, float(omega_in_rad_s), float(tau_in_Nm), float(tau_load_Nm),
                                  config=cfg)
            z[U] += float(te_offset_m)
            z[VU] += float(te_rate_m_s)
            self._config = cfg
            self._tab = self._get_tables(self._tab.h, cfg, 1)
            self._refresh_excitation(z, book=False, fresh=True)
            bad = [k for k, v in self._margins(z, 0.0) if v < 0.0]
            if not bad or self._config_after(bad[0]) in tried:
                break
            cfg = self._config_after(bad[0])
        self._z = z
        self._settle_config(z)
        self._ring = 0
        self._fast_contact = self._exc is None and self._config == FULL
        # the equilibrium start has no stiff modal content relative to any slow manifold: a lag of
        # 1/rate makes the acceleration correction vanish at t = 0
        tab = self._tab
        if tab.stiff_S is not None:
            lam = tab.stiff_lam[self._cell(tab, float(z[TH]))[0]]
            self._lag = [-1.0 / x for x in lam]
        else:
            self._lag = []
        self._lag_tau = 0.0
        self._energy[:] = 0.0
        self._K_last = self._coeffs_now()[0]
        self._energy[6] = self.model.stored_energy(z, self._K_last)
        self._stored0 = self._energy[6]
        self._kdirty = True

    def get_state(self) -> np.ndarray:
        """Complete internal state as a flat float array (copy): the augmented state (mechanical,
        shaft, excitation and observer states), segment, contact configuration, excitation
        polynomials, energy integrals and the stiff modes' lags."""
        self._need_init()
        exc = self._exc
        flat = [0.0] * 15 if exc is None else [v for part in exc for v in (part or (0.0, 0.0, 0.0))]
        head = [float(self._g), self._base, self._K_last, self._time, self._lag_tau,
                float(self._config), self._clock, float(exc is not None),
                float(self._tab.direction), float(self._ring)]
        return np.concatenate([self._z, np.array(head + flat), self._energy,
                               np.asarray(self._lag, dtype=float)])

    def set_state(self, s) -> None:
        """Restore a state from :meth:`get_state` (restoring then stepping reproduces bit for bit).

        Every value is checked first (:meth:`check_state`); a state the model cannot have raises
        :class:`~gearte_physics.errors.StateError` (a ``ValueError``) naming the value, and the
        simulator keeps its previous state.
        """
        s = self.check_state(s)
        n = self._n
        ne = len(ENERGY_NAMES)
        g, cfg = int(s[n]), int(s[n + 5])
        keep = dict(self.__dict__)
        try:
            self._z = s[:n].copy()
            self._g = g
            self._base = float(s[n + 1])
            self._K_last = float(s[n + 2])
            self._time = float(s[n + 3])
            self._lag_tau = float(s[n + 4])
            self._config = cfg
            self._clock = float(s[n + 6])
            direction = int(s[n + 8])
            self._ring = int(s[n + 9])
            self._tab = self._get_tables(self._tab.h, cfg, direction)
            o = n + _HEAD
            if s[n + 7]:
                v = s[o:o + 15].tolist()
                pres = self.model.seg_slots[g]
                self._exc = tuple(tuple(v[3 * j:3 * j + 3]) if pres[j] else None for j in range(4)) + (tuple(v[12:15]),)
            else:
                self._exc = None
            o += 15
            self._energy = s[o:o + ne].copy()
            self._lag = s[o + ne:].tolist()
            if len(self._lag) != len(self._tab.stiff_rates):
                raise StateError(f"state has {len(self._lag)} stiff-mode lags, the model "
                                 f"{len(self._tab.stiff_rates)} (state length {s.size}, expected "
                                 f"{o + ne + len(self._tab.stiff_rates)})")
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(keep)
            raise
        self._fast_contact = self._exc is None and cfg == FULL
        self._kdirty = True

    def check_state(self, s) -> np.ndarray:
        """``s`` as a float array if it is a state this simulator's model can have, else StateError.

        Checked: a flat array of numbers of :meth:`get_state`'s layout, every value finite; the
        segment an integer in [0, n_seg), the configuration 0..15 or BACK, direction +-1, the
        excitation flag 0 or 1, ring an integer in [0, 20]; ``|theta_p| < THETA_LIMIT_RAD``,
        ``|omega_p| < 1e4`` rad/s, centre displacements and TE within 1 m; the segment base a whole
        number of revolutions with ``theta_p - base`` inside the segment; time, clock, lag_tau and
        K_last not negative, lag_tau at most 1e-2 s. (The number of stiff-mode lags is checked by
        :meth:`set_state`, against the tables of the state's configuration.)
        """
        try:
            s = np.array(s, dtype=float)
        except (TypeError, ValueError) as e:
            raise StateError(f"state must be a flat array of numbers ({e})") from None
        n, mm = self._n, self.model
        ne = len(ENERGY_NAMES)
        need = n + _HEAD + 15 + ne
        if s.ndim != 1 or s.size < need:
            raise StateError(f"state must be a flat array of at least {need} values, got shape {s.shape}")
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            j = int(bad[0])
            raise StateError(f"state value {self._state_name(j)} must be finite, got {float(s[j])!r}")
        g, base, K_last, time, lag_tau, cfg, clock, exc_on, direction, ring = s[n:n + _HEAD].tolist()

        def whole(x, lo, hi):
            return lo <= x <= hi and x == math.floor(x)

        if not whole(g, 0, mm.n_seg - 1):
            raise StateError(f"state segment index must be an integer in [0, {mm.n_seg - 1}], got {g!r}")
        if not (whole(cfg, 0, 15) or cfg == BACK):
            raise StateError(f"state contact configuration must be one of 0..15 or {BACK}, got {cfg!r}")
        if direction not in (-1.0, 1.0):
            raise StateError(f"state direction must be -1 or 1, got {direction!r}")
        if exc_on not in (0.0, 1.0):
            raise StateError(f"state excitation flag must be 0 or 1, got {exc_on!r}")
        if not whole(ring, 0, _RING_STEPS):
            raise StateError(f"state ring count must be an integer in [0, {_RING_STEPS}], got {ring!r}")
        th, om = float(s[TH]), float(s[OM])
        if not abs(th) < THETA_LIMIT_RAD:
            raise StateError(f"state theta_p must be within +-{THETA_LIMIT_RAD:g} rad, got {th!r}")
        if not abs(om) < _OMEGA_LIMIT:
            raise StateError(f"state omega_p must be within +-{_OMEGA_LIMIT:g} rad/s, got {om!r}")
        for j in (XP, YP, XG, YG, U):
            if not abs(s[j]) <= _DISPLACEMENT_LIMIT_M:
                raise StateError(f"state value {_STATE_NAMES[j]} must be within +-{_DISPLACEMENT_LIMIT_M:g} m, "
                                 f"got {float(s[j])!r}")
        revs = base / self._two_pi
        if not (abs(base) < THETA_LIMIT_RAD + 2 * self._two_pi and abs(revs - round(revs)) <= 1e-9 * max(1.0, abs(revs))):
            raise StateError(f"state segment base must be a whole number of revolutions (2 pi k rad) within "
                             f"+-{THETA_LIMIT_RAD:g} rad, got {base!r}")
        g = int(g)
        rel, tol = th - base, 1e-6 * max(1.0, abs(th) * 1e-9)
        if not mm.seg_start[g] - tol <= rel <= mm.seg_end[g] + tol:
            raise StateError(f"state theta_p - segment base = {rel!r} rad is outside segment {g} "
                             f"[{mm.seg_start[g]!r}, {mm.seg_end[g]!r}] rad")
        for name, v, hi in (("time", time, math.inf), ("clock", clock, math.inf), ("K_last", K_last, math.inf),
                            ("lag_tau", lag_tau, _MAX_STEP_S)):
            if not 0.0 <= v <= hi:
                raise StateError(f"state {name} must be in [0, {hi:g}], got {v!r}")
        return s

    def _state_name(self, j: int) -> str:
        """The name of value j of :meth:`get_state`'s layout (for messages)."""
        n = self._n
        if j < len(_STATE_NAMES):
            return _STATE_NAMES[j]
        if j < n:
            return f"z[{j}] (shaft or observer state)"
        if j < n + _HEAD:
            return HEAD_NAMES[j - n]
        if j < n + _HEAD + 15:
            return f"excitation polynomial [{j - n - _HEAD}]"
        if j < n + _HEAD + 15 + len(ENERGY_NAMES):
            return f"energy {ENERGY_NAMES[j - n - _HEAD - 15]}"
        return f"stiff-mode lag [{j - n - _HEAD - 15 - len(ENERGY_NAMES)}]"

    def _need_init(self):
        if self._z is None:
            raise RuntimeError("call initialise() before stepping or reading outputs")

    # ---- lookups -----------------------------------------------------------------------------
    def _coeffs_now(self):
        """(K, Kf) of the model at the current angle (Kf with the current sliding direction)."""
        tab = self._tab
        i, w = self._cell(tab, float(self._z[TH]))
        K, Kf = tab.K, tab.Kf
        kf = Kf[i] + w * (Kf[i + 1] - Kf[i])
        return K[i] + w * (K[i + 1] - K[i]), (-kf if self._z[OM] < 0.0 and tab.direction > 0 else kf)

    # ---- stepping ----------------------------------------------------------------------------
    def step(self, tau_in_Nm: float, tau_load_Nm: float, h_s: float) -> None:
        """Advance by h_s (s) with the input torques (N m) held constant over the step.

        Raises DivergenceError for non-finite inputs or when the state becomes non-finite.
        """
        if self._kz is not None and not self._kdirty:
            # the kernel's entry: it checks the inputs, h and the rotation direction itself (SWITCH:
            # nothing done, the general path below); see _kernel_step for the other return codes
            S = self._kS
            S[34] = tau_in_Nm        # kernel.S_TAU_IN, S_TAU_LOAD, S_H, S_MODE
            S[35] = tau_load_Nm
            S[36] = h_s
            S[39] = 0.0
            rc = self._kstep(self._ksimp)
            if rc != 8:              # kernel.SWITCH
                self._kernel_after(rc, tau_in_Nm, tau_load_Nm, h_s, self._tab)
                return
        z = self._z
        if z is None:
            self._need_init()
        if not (math.isfinite(tau_in_Nm) and math.isfinite(tau_load_Nm)):
            raise DivergenceError(f"inputs must be finite, got tau_in={tau_in_Nm!r}, tau_load={tau_load_Nm!r}")
        tab = self._tab
        om = z[OM]
        direction = -1 if (om < 0.0 and self.model.mu > 0.0) else 1
        if h_s != tab.h or direction != tab.direction:
            if not (isinstance(h_s, (int, float)) and math.isfinite(h_s) and 0 < h_s <= 1e-2):
                raise ValueError(f"h_s must be in (0, 1e-2] s, got {h_s!r}")
            tab = self._tab = self._get_tables(float(h_s), self._config, direction)
            if len(self._lag) != len(tab.stiff_rates):
                self._lag = [0.0] * len(tab.stiff_rates)
                self._lag_tau = 0.0
            self._kdirty = True
        if self._kz is not None:
            self._kernel_step(tau_in_Nm, tau_load_Nm, h_s, tab)
        else:
            self._step_python(z, tau_in_Nm, tau_load_Nm, h_s, tab)

    def _step_python(self, z, tau_in_Nm, tau_load_Nm, h_s, tab):
        """The step's definition (the kernel follows it): inputs, excitation, level, substeps."""
        om = z[OM]
        z[TIN] = tau_in_Nm
        z[TLOAD] = tau_load_Nm
        gapseg = self._gap_seg
        if self._sources and not (gapseg is not None and gapseg[self._g]):
            self._refresh_excitation(z, tab)
        # substep: h/2**lv, the smallest lv keeping the pinion rotation per substep below the limit
        lv = 0
        adv = om * h_s if om > 0 else -om * h_s
        while adv > self.max_substep_angle and lv < 3:
            adv *= 0.5
            lv += 1
        if gapseg is not None and lv < _GAP_LEVEL and self._near_gap(z[TH], om, h_s):
            lv = _GAP_LEVEL    # over a broken tooth's gap: short substeps, excitation refreshed in each
        if lv < _CONTACT_LEVEL and (self._config & self._nominal[self._g]) != self._nominal[self._g]:
            lv = _CONTACT_LEVEL   # a pair is out of contact: short substeps so that brief contacts are seen
        if self._ring:
            # after an impact or a separation the bearings ring (lightly damped): short substeps keep
            # the 4th-order Magnus error of the excited modes at the level of the smooth motion
            self._ring -= 1
            if lv < _CONTACT_LEVEL:
                lv = _CONTACT_LEVEL
        tau = h_s / (1 << lv)
        for k in range(1 << lv):
            z = self._substep(z, k, tau, lv)
        self._finish_step(z, h_s)

    def _substep(self, z, k, tau, lv, refresh=True):
        """Substep k (of length tau = h/2**lv) of a step: the excitation refreshed where it is curved
        (``refresh``), one CF4 step from the tables when it stays inside the segment and no contact
        function changes sign, else the careful path (:meth:`Stepper._substep_events`)."""
        if refresh:
            gapseg = self._gap_seg
            if gapseg is not None and gapseg[self._g]:
                self._refresh_excitation(z, self._tab)
            elif self.model.extended and k and (self._config & 12 or
                                                (self._config & 2 and self.model.seg_corner[self._g])):
                self._refresh_excitation(z, self._tab)   # a tip-corner contact carries: its gap is curved
            elif k and self.model.seg_relief[self._g]:
                self._refresh_excitation(z, self._tab)   # a pair inside its tip relief: q = sum k e / K curved
        tab = self._tab
        th = z[TH]
        om = z[OM]
        start, invdx, mmax, off, end = tab.seginfo[self._g]
        base = self._base
        if not self.track_energy and om > 0.0 and th + 1.02 * om * tau + 2e-4 < base + end:
            # CF4: exp(tau/2 A(th + 5 om tau/6)) exp(tau/2 A(th + om tau/6)), A interpolated
            Phh = tab.Phi[lv + 1]
            Dhh = tab.dPhi(lv + 1)
            c0 = (th - base - start) * invdx
            dc = om * tau * invdx
            c = c0 + dc * 0.16666666666666666
            i = int(c)
            if i >= mmax:
                i = mmax - 1
            zm = (Phh[off + i] + (c - i) * Dhh[off + i]) @ z
            c = c0 + dc * 0.8333333333333334
            i = int(c)
            if i >= mmax:
                i = mmax - 1
            zn = (Phh[off + i] + (c - i) * Dhh[off + i]) @ zm
            # contact functions checked at the end and near the middle (zm ~ the state at tau/2)
            beta = self.model.beta
            if zn[TH] < base + end and ((
                    zn[U] + zn[YP] - zn[YG] + beta * (zn[VU] + zn[VYP] - zn[VYG]) >= 0.0 and
                    zm[U] + zm[YP] - zm[YG] + beta * (zm[VU] + zm[VYP] - zm[VYG]) >= 0.0)
                    if self._fast_contact else (self._contact_ok(zn, self._clock + tau) and
                                                self._contact_ok(zm, self._clock + 0.5 * tau))):
                self._clock += tau
                self._lag_tau = tau      # lags at the CF4 fixed point (relaxation e^-rate tau ~ 0)
                return zn
        return self._substep_events(z, tau, lv, tab)

    def _finish_step(self, z, h_s):
        self._z = z
        self._time += h_s
        self._check_finite(z)
        if self.track_energy:
            K = self._coeffs_now()[0]
            self._param_jump(z, K)
            self._energy[6] = self.model.stored_energy(z, self._K_last)

    def _check_finite(self, z):
        if not (math.isfinite(z[TH]) and math.isfinite(z[OM]) and math.isfinite(z[U])
                and math.isfinite(z[VU])):
            raise DivergenceError(f"state became non-finite at t = {self._time:.6g} s")
        if not -_OMEGA_LIMIT < z[OM] < _OMEGA_LIMIT:
            raise DivergenceError(f"omega_in must stay within +-{_OMEGA_LIMIT:g} rad/s (model range), "
                                  f"got {float(z[OM]):.6g} rad/s at t = {self._time:.6g} s")
        if not -THETA_LIMIT_RAD < z[TH] < THETA_LIMIT_RAD:
            raise DivergenceError(f"theta_p must stay within +-{THETA_LIMIT_RAD:g} rad (model range), "
                                  f"got {float(z[TH]):.6g} rad at t = {self._time:.6g} s")

    # ---- outputs -----------------------------------------------------------------------------
    def outputs(self) -> dict:
        """Current outputs (SI) by name (``OUTPUT_NAMES``); see :meth:`output_values`."""
        return dict(zip(OUTPUT_NAMES, self.output_values()))

    def record(self, tau_in_Nm: float, tau_load_Nm: float, n_steps: int, h_s: float) -> dict:
        """The current outputs, then ``n_steps`` steps of ``h_s`` (s) with the torques (N·m) held.

        Returns ``{name: array of n_steps + 1}`` for every name of ``OUTPUT_NAMES``: the same grid as
        ``gearte_physics.reference.reference_run`` with ``output_interval_s = h_s`` from the same
        initialised state, so the two compare sample by sample.
        """
        rows = [self.output_values()]
        for _ in range(int(n_steps)):
            self.step(tau_in_Nm, tau_load_Nm, h_s)
            rows.append(self.output_values())
        return dict(zip(OUTPUT_NAMES, np.array(rows).T))

    def output_values(self) -> list:
        """Current outputs (SI) as a list in ``OUTPUT_NAMES`` order (the FMU's fast path).

        ``TE = Rb1 theta_p - Rb2 theta_g`` and ``DTE`` (m, along the line of action, positive =
        teeth compressed), of the gear BODIES; ``TE_angle = TE / Rb2`` (rad); ``theta_in``,
        ``theta_out``, ``omega_in``, ``omega_out`` at the SHAFT ENDS (= the bodies with a rigid drive
        line), ``theta_p`` ... ``omega_g`` of the bodies; accelerations of the centres (m/s^2);
        ``k_mesh`` the stiffness of the loaded pairs (N/m, 0 in flight) and ``F_mesh`` the mesh force
        (N, > 0 drive flank, < 0 back flank, 0 in flight); ``contact`` 1 / 0 / -1 (as a float);
        ``F_b*`` the bearing forces on the housing (N); ``a_housing`` the observer chain's first
        output (m/s^2; 0 without a chain).
        """
        z = self._z
        if z is None:
            self._need_init()
        if self._kz is not None and self._tab.stiff_S is None:
            if self._kdirty:
                self._kpush()
            tab = self._tab
            if tab is not self._kreg_for:
                self._ksim.reg = self._kregister(tab)
                self._kreg_for = tab
            if self._koutputs(self._ksimp):
                self._kbad_state("output_values")
            return self._kout.tolist()
        return self._output_values_python(z)

    def _output_values_python(self, z):
        mm = self.model
        zl = z.tolist()
        xp, yp, xg, yg, u, th, vxp, vyp, vxg, vyg, vu, om = zl[:12]
        K, Kf = self._coeffs_now()
        Rb1, Rb2 = mm.Rb1, mm.Rb2
        wz = u + yp - yg + zl[E0] + mm.beta * (vu + vyp - vyg + zl[E1])
        cfg = self._config
        contact = contact_sign(cfg, mm.seg_slots[self._g], mm.seg_has_k[self._g])
        if contact == 0:
            F = Ff = 0.0
            K = 0.0
        else:
            F = K * wz
            Ff = Kf * wz
            if contact > 0 and F < 0.0:    # round-off of a pair exactly at release
                F = 0.0
            elif contact < 0 and F > 0.0:
                F = 0.0
        dax_p = day_p = dax_g = day_g = 0.0
        tab = self._tab
        if tab.stiff_S is not None:
            # the stiff (overdamped bearing) modal coordinates relaxed to the coefficients frozen
            # `lag` s before now; move them to the current coefficients' slow manifold (transients
            # are kept): da = sum_j -omega (1 + lambda_j lag_j) H_j z
            i, _w = self._cell(tab, th)
            lt = self._lag_tau
            if lt:
                Hb = tab._H_bulk.get(lt)
                if Hb is None:
                    Hb = tab.bulk_H(lt)
                dax_p, day_p, dax_g, day_g = (Hb[i] @ z).tolist()
                dax_p *= -om
                day_p *= -om
                dax_g *= -om
                day_g *= -om
            else:
                k = min(tab.n_stiff, len(self._lag))
                lam = tab.stiff_lam[i]
                T = (tab.stiff_H[i] @ z).tolist()
                for j in range(k):
                    a = -om * (1.0 + lam[j] * self._lag[j])
                    Tj = T[j]
                    dax_p += a * Tj[0]
                    day_p += a * Tj[1]
                    dax_g += a * Tj[2]
                    day_g += a * Tj[3]
        om_g = (Rb1 * om - vu) / Rb2
        th_g = (Rb1 * th - u) / Rb2
        th_in, om_in, th_out, om_out = th, om, th_g, om_g
        if mm.flex_in:
            th_in += zl[mm.A_IN]
            om_in += zl[mm.VA_IN]
        if mm.flex_out:
            th_out -= zl[mm.A_OUT]
            om_out -= zl[mm.VA_OUT]
        fbxp, fbyp, fbxg, fbyg = (float(np.dot(r, z)) for r in mm.C_bearing)   # centre - seat
        return [  # OUTPUT_NAMES order
            om_in, om_out, th_in, th_out,                               # shaft ends
            u, u + yp - yg, u / Rb2,                                    # TE, DTE, TE_angle
            xp, yp, xg, yg,
            (Ff - fbxp) / mm.mp + dax_p,                                # ax_p
            (-F - fbyp) / mm.mp + day_p,                                # ay_p
            (-Ff - fbxg) / mm.mg + dax_g,                               # ax_g
            (F - fbyg) / mm.mg + day_g,                                 # ay_g
            K, F,                                                       # k_mesh, F_mesh
            float(contact), th, th_g, om, om_g,                         # contact, bodies
            fbxp, fbyp, fbxg, fbyg,                                     # bearing forces
            0.0 if self._obs is None else float(self._obs @ z),         # a_housing
        ]

    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`initialise` (s)."""
        return self._time

    @property
    def contact_config(self) -> int:
        """The contact configuration (``mesh_model.FULL``, ``S0``, ``S1``, ``FREE``, ``BACK``)."""
        return self._config
