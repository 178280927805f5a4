"""Facts about the careful path's contact-event search (stepping.Stepper._locate): the root of the
ends' cubic it starts from, the contact functions' rates its Newton steps take, and the result's
definition (the violated end of a bracket narrower than 1e-13 s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearte_physics import stepping
from gearte_physics.dynamics import GearPairParameters, GearPairSimulator
from gearte_physics.stepping import _EVENT_TOL_S, hermite_root

H = 1e-4


def test_hermite_root_brackets_a_root_of_the_cubic():
    """For cubics with values fa >= 0 > fb at the ends of [a, b] (random slopes, several scales of
    a and b), the point returned lies in [a, b] and the cubic changes sign within 1e-12 (b - a) (or
    4 ulps) of it, or is 0 there to the rounding of its evaluation (64 eps of its terms). Why that holds: the iteration is Newton on the cubic, kept in a shrinking bracket of its own,
    stopped when a step is at most 1e-15 of the interval; near a simple root the error is then far
    below a step, and at a multiple root the bracket still straddles the sign change."""
    rng = np.random.default_rng(20261224)
    for _ in range(2000):
        a = float(rng.uniform(0.0, 1e-4))
        b = a + float(10.0 ** rng.uniform(-12, -4))
        fa = float(10.0 ** rng.uniform(-20, -6))
        fb = -float(10.0 ** rng.uniform(-20, -6))
        ra = float(rng.normal()) * 10.0 ** rng.uniform(-6, 0)
        rb = float(rng.normal()) * 10.0 ** rng.uniform(-6, 0)
        t = hermite_root(a, fa, ra, b, fb, rb)
        assert a <= t <= b

        def p(x):
            s = (x - a) / (b - a)
            h = b - a
            return ((2 * s ** 3 - 3 * s ** 2 + 1) * fa + (s ** 3 - 2 * s ** 2 + s) * h * ra
                    + (3 * s ** 2 - 2 * s ** 3) * fb + (s ** 3 - s ** 2) * h * rb)

        d = max(1e-12 * (b - a), 4 * math.ulp(t))     # (1e-12 of a short interval far from 0: t's ulps)
        lo, hi = max(a, t - d), min(b, t + d)
        noise = 64 * 2.0 ** -52 * (abs(fa) + abs(fb) + (b - a) * (abs(ra) + abs(rb)))
        assert p(lo) * p(hi) <= 0.0 or abs(p(t)) <= noise, (a, b, fa, fb, ra, rb, t)


@pytest.fixture(scope="module")
def searches():
    """The rig, cracked, ISO grade 7 (specimens 3 and 1, mounting 2), 600 rpm, 10 N.m, on the Python
    path: a nominal pair loses and regains contact many times per mesh period. Every search of
    the first 800 steps is recorded with its inputs and result (the simulator's own call)."""
    p = GearPairParameters.from_preset("rig", "crack", accuracy_grade=7, pinion_specimen=3, gear_specimen=1,
                                       mounting=2)
    sim = GearPairSimulator(p, H, use_kernel=False)
    tau_load = 10.0 * p.base_radius_gear_m / p.base_radius_pinion_m
    sim.initialise(600 * 2 * math.pi / 60, 10.0, tau_load)
    found = []
    locate = stepping.Stepper._locate

    def recorded(self, z0, dt, lv, tab, c0, key, t_max, zb=None):
        t = locate(self, z0, dt, lv, tab, c0, key, t_max, zb)
        if 0.0 < t < t_max:       # a root bracketed and located: the function there, now
            def f(s):
                return self._margin_of(self._advance(z0, s, lv, tab, None), c0 + s, key)
            d = 1e-9              # the central difference's half step, inside one binary piece
            q = tab.quantum
            inside = 0.0 < t - d and t + d < t_max and math.floor((t - d) / q) == math.floor((t + d) / q)
            found.append(dict(key=key, t=t, f_t=f(t), f_before=f(max(t - _EVENT_TOL_S, 0.0)),
                              rate=self._margin_rate(tab, self._advance(z0, t, lv, tab, None), c0 + t, key),
                              difference=(f(t + d) - f(t - d)) / (2 * d) if inside else None))
        return t

    mp = pytest.MonkeyPatch()
    mp.setattr(stepping.Stepper, "_locate", recorded)
    try:
        for _ in range(800):
            sim.step(10.0, tau_load, H)
    finally:
        mp.undo()
    return found


def test_each_located_event_is_the_violated_end_of_a_bracket_narrower_than_the_tolerance(searches):
    """The time returned is on the violated side (its contact function < 0) and the function is
    >= 0 one tolerance (1e-13 s) earlier: the root lies within 1e-13 s before it. (A second root
    within 1e-13 s of the first would break the second test; the functions' rates, ~1e-2 m/s,
    and their jumps where the trial advances change their binary pieces, ~1e-11 m, keep roots
    ~1e-9 s apart at the least.)"""
    assert len(searches) > 100
    assert {"r", "e"} <= {s["key"][0] for s in searches}
    for s in searches:
        assert s["f_t"] < 0.0 <= s["f_before"], s


def test_contact_function_rate_is_its_time_derivative(searches):
    """``_margin_rate`` (one product of the six rows of A for DTE and its rate, plus the excitation
    polynomial's derivative) equals the central difference of the contact function along the
    exactly propagated state, at each located root, within 1e-3 of the rate. The difference's step
    (2e-9 s) stays inside one binary piece of the trial advances (whose ends make the function
    jump by ~1e-11 m); what the two leave apart: the difference's truncation (2e-9 s against the
    housing modes' 4e-5 s: 1e-9), its rounding (~1e-20 m / 1e-9 s against rates of ~1e-2 m/s) and
    the rate's A taken at the state's angle rather than along the remainder's piece (the
    stiffness changes by ~1e-4 over a quantum's rotation)."""
    checked = [s for s in searches if s["difference"] is not None]
    assert len(checked) > 50
    for s in checked:
        assert abs(s["rate"] - s["difference"]) <= 1e-3 * abs(s["rate"]), s
