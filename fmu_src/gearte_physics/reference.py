"""Reference integration of the 6-DOF gear-pair model (the equations of :mod:`gearte_physics.dynamics`).

Integrates the SAME model as :class:`~gearte_physics.dynamics.GearPairSimulator` but with the
coefficients evaluated continuously along the trajectory (stiffness interpolated in the actual
pinion angle, friction arms at the actual contact points, runout and a broken tooth's gap from the
actual shaft angles) by
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10 by default), piecewise between the jumps: every
pair entry, pair exit and pitch-point crossing is located as a terminal event on the pinion angle and
the integration restarts there with the coefficients of the next segment. Slow (seconds per tenth of a
simulated second); for benchmarks, tests and regenerating reference results.

Example
-------
>>> from gearte_physics.presets import get_preset
>>> from gearte_physics.dynamics import GearPairParameters
>>> params = GearPairParameters.from_preset(get_preset("table2"), "healthy", points_per_mesh=40)
>>> out = reference_run(params, 62.83, 10.0, 10.0 * 48 / 19, t_end_s=2e-3, output_interval_s=1e-4)
>>> out["TE"].shape
(21,)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from .dynamics import (E0, E1, E2, N_MECH, OM, TH, TIN, TLOAD, U, VU, VXG, VXP, VYG, VYP,
                       GearPairParameters, equilibrium_state)
from .errors import DivergenceError

__all__ = ["reference_run"]


def _outputs(mm, t, Y, coeffs, accel):
    """Output dict from mechanical states Y (12, M) with coefficient arrays and accelerations."""
    Rb1, Rb2 = mm.Rb1, mm.Rb2
    xp, yp, xg, yg, u, th, vxp, vyp, vxg, vyg, vu, om = Y
    K, F = coeffs
    return {
        "time": t,
        "omega_in": om, "omega_out": (Rb1 * om - vu) / Rb2,
        "theta_in": th, "theta_out": (Rb1 * th - u) / Rb2,
        "TE": u, "DTE": u + yp - yg, "TE_angle": u / Rb2,
        "x_p": xp, "y_p": yp, "x_g": xg, "y_g": yg,
        "ax_p": accel[0], "ay_p": accel[1], "ax_g": accel[2], "ay_g": accel[3],
        "k_mesh": K, "F_mesh": F,
    }


def reference_run(params: GearPairParameters, omega_in_rad_s: float, tau_in_Nm: float,
                  tau_load_Nm: float, t_end_s: float, output_interval_s: float, *,
                  rtol: float = 1e-10, method: str = "DOP853") -> dict:
    """Reference solution with constant inputs from the simulator's initial state.

    Parameters
    ----------
    params : GearPairParameters
    omega_in_rad_s : float
        Initial pinion speed (rad/s); the start is the static equilibrium deflection at theta_in = 0,
        exactly as :meth:`GearPairSimulator.initialise`.
    tau_in_Nm, tau_load_Nm : float
        Constant driving and load torques (N m).
    t_end_s, output_interval_s : float
        End time and output spacing (s); outputs at ``k * output_interval_s`` for k = 0..round(t_end/dt).
    rtol : float
        Relative tolerance (default 1e-10); absolute tolerances are 1e-10 of the physical scales
        (1e-16 m for displacements).
    method : str
        ``solve_ivp`` method (default ``"DOP853"``; ``"Radau"`` also works).

    Returns
    -------
    dict
        ``"time"`` and every name of :data:`~gearte_physics.dynamics.OUTPUT_NAMES`, as arrays.
    """
    if not (math.isfinite(t_end_s) and t_end_s > 0):
        raise ValueError(f"t_end_s must be > 0 s, got {t_end_s!r}")
    if not (math.isfinite(output_interval_s) and 0 < output_interval_s <= t_end_s):
        raise ValueError(f"output_interval_s must be in (0, t_end_s], got {output_interval_s!r}")
    if not (math.isfinite(omega_in_rad_s) and omega_in_rad_s > 0):
        raise ValueError(f"omega_in_rad_s must be > 0 rad/s (forward rotation), got {omega_in_rad_s!r}")
    mm = params.model
    n = mm.n
    z0 = equilibrium_state(params, float(omega_in_rad_s), float(tau_in_Nm), float(tau_load_Nm))
    n_out = int(round(t_end_s / output_interval_s)) + 1
    t_grid = np.arange(n_out) * output_interval_s
    Y_out = np.full((N_MECH, n_out), np.nan)
    K_out = np.full(n_out, np.nan)
    F_out = np.full(n_out, np.nan)
    acc_out = np.full((4, n_out), np.nan)
    atol = 1e-10 * mm.scale[:N_MECH]
    two_pi = 2 * math.pi
    g = mm.segment_of(0.0)
    base = 0.0
    P = mm.P
    Rb1, Rb2 = mm.Rb1, mm.Rb2
    runout = mm.runout
    zfull = np.zeros(n)
    zfull[TIN] = tau_in_Nm
    zfull[TLOAD] = tau_load_Nm

    def coeffs_at(g, base, th):
        nper = mm.segments[g][0]
        phi = th - base - nper * P
        return [float(c) for c in mm.coefficients(g, phi)]

    def augmented(y, g):
        zfull[:N_MECH] = y
        if runout:          # runout and/or broken-tooth gap, exact at the current angles
            thg = (Rb1 * y[TH] - y[U]) / Rb2
            omg = (Rb1 * y[OM] - y[VU]) / Rb2
            zfull[E0], zfull[E1], zfull[E2] = mm.excitation_poly(y[TH], y[OM], thg, omg, segment=g)
        return zfull

    def rhs_factory(g, base):
        def rhs(t, y):
            K, Kf, Kfp, Kfg = coeffs_at(g, base, y[TH])
            A = mm.A0[:N_MECH] + K * mm.AK[:N_MECH] + Kf * mm.Af[:N_MECH] + Kfp * mm.Afp[:N_MECH] \
                + Kfg * mm.Afg[:N_MECH]
            return A @ augmented(y, g)
        return rhs

    t0 = 0.0
    y0 = z0[:N_MECH].copy()
    k_next = 0
    for _guard in range(10_000_000):
        end_abs = base + mm.seg_end[g]

        def ev(t, y, end_abs=end_abs):
            return y[TH] - end_abs
        ev.terminal = True
        ev.direction = 1.0
        if y0[OM] <= 0:
            raise DivergenceError("reference_run needs forward rotation (omega_in > 0) throughout")
        sol = solve_ivp(rhs_factory(g, base), (t0, t_end_s), y0, method=method, rtol=rtol, atol=atol,
                        events=ev, dense_output=True)
        if sol.status < 0:
            raise DivergenceError(f"reference integration failed: {sol.message}")
        t1 = sol.t[-1]
        y1 = sol.y[:, -1]
        # grid points inside [t0, t1]
        k_stop = k_next
        while k_stop < n_out and t_grid[k_stop] <= t1 + 1e-15:
            k_stop += 1
        if k_stop > k_next:
            tt = t_grid[k_next:k_stop]
            Y = sol.sol(tt)
            Y_out[:, k_next:k_stop] = Y
            rhs = rhs_factory(g, base)
            for c, k in enumerate(range(k_next, k_stop)):
                y = Y[:, c]
                K, Kf, _, _ = coeffs_at(g, base, y[TH])
                z = augmented(y, g)
                F = K * float(mm.w_row @ z)
                d = rhs(tt[c], y)
                K_out[k] = K
                F_out[k] = F
                acc_out[:, k] = d[[VXP, VYP, VXG, VYG]]
            k_next = k_stop
        if sol.status == 0 or k_next >= n_out:
            break
        # crossed a jump: continue in the next segment
        t0, y0 = t1, y1.copy()
        g += 1
        if g >= mm.n_seg:
            g = 0
            base += two_pi
    out = _outputs(mm, t_grid, Y_out, (K_out, F_out), acc_out)
    return {k: np.asarray(v) for k, v in out.items()}
