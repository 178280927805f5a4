"""Tooth faults of the pinion (driving gear), in SI units, and the text grammar that names them.

Fault kinds (each on one pinion tooth; teeth are numbered in the order they enter mesh, tooth 0 being
the one whose pair enters contact at pinion angle 0):

* :class:`RootCrack` -- a straight root crack (Tian 2004; Chen & Shao 2011; paper §3.2): length ``c1``
  up to the tooth centre line and ``c2`` beyond it, inclination ``v`` measured from the tooth centre
  line, starting on the loaded flank at the root section unless ``start_y_m`` says otherwise. It
  shrinks the effective section of every section above the crack tip level whose half thickness
  exceeds ``h_c``: the cracked-side half thickness becomes ``h_c1 = h_start - c1 sin v`` (Tian's
  reading, not the over-severe ``h_start - c1``) or, beyond the centre line, ``-h_c2 = -c2 sin v``.
* :class:`BrokenTooth` -- the tooth is missing; its pair carries nothing (the paper's formula 37).
* :class:`Pitting` -- surface pits on the loaded flank (Liang, Zuo & Patel 2014; paper §3.3), made of
  :class:`CircularPit` rows (``count`` equal pits side by side along the face) and/or
  :class:`RectangularPit` patches. Pits remove width ``dL(y)``, area and inertia; Hertz uses the
  reduced width at the contact point.

A :class:`FaultSet` holds any combination on different teeth. :func:`parse_fault` reads the grammar
``healthy | crack:<pct> | pitting:<pct> | broken | double-crack:<pct>`` with an optional ``@<tooth>``
(default 0), the rig's physical faults by bare word (``crack``, ``pitting``, ``double-crack``,
``broken`` with preset ``rig``), or a JSON object text (schema: ``docs/faults.md``). The tooth is ASCII
decimal digits (blanks around them allowed), a pinion tooth's index; a ``:`` or ``@`` with nothing
after it is refused (never read as the default level or tooth).

Without Strings (FMI tools that set no String parameter): :data:`FAULT_CLASS_FORMS` is the one table
of GearPair.fmu's ``fault_class`` / ``fault_severity`` / ``fault_tooth``; :func:`fault_from_class`
turns such a triple into the grammar's text and :func:`fault_class_form` a text into the triple.

Levels
------
``crack:<pct>``: percent of the full crack path ``2 c1max`` at ``v = 45 deg`` from the root, where
``c1max sin v`` is the half thickness at the crack start (Table 3: 10/30/50/70 % give c1 = 0.2/0.6/1.0
c1max and, for 70 %, c2 = 0.4 c1max). For Table 2 the geometry gives c1max = 3.905 mm; the paper's
Table 3 prints 3.911 mm (0.15 % apart). 100 % is a broken tooth.

``pitting:<pct>``: the paper's levels only -- 30 % (4 circular pits, r 1 mm, at the pitch circle), 50 %
(7 pits), 80 % (7 pits plus 5 secondary pits 1.5 mm further toward the tip). The paper's depth
``h_p = 0.005`` (5 mm) exceeds the tooth's half thickness and cannot be literal; it is read as a
dropped digit, 0.0005 m: ``DEFAULT_PIT_DEPTH_M = 0.5 mm``. Dimensions are for Table 2's module
(3.175 mm) and scale with the module for other presets.

``double-crack:<pct>@t``: the same crack on teeth ``t`` and ``t + 2`` (one healthy tooth between).

Example
-------
>>> from gearte_physics.faults import parse_fault
>>> fs = parse_fault("crack:50@3", preset="table2")
>>> fs.faults[0].tooth, round(fs.faults[0].c1_m * 1e3, 3)
(3, 3.905)
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass

import numpy as np

from .geometry import GearGeometry, GearPair
from .presets import RIG_FAULTS_PAPER, Preset, get_preset

__all__ = [
    "RootCrack", "BrokenTooth", "CircularPit", "RectangularPit", "Pitting", "FaultSet",
    "parse_fault", "faults_from_dict", "table3_crack", "seed_pitting", "rig_fault",
    "DEFAULT_PIT_DEPTH_M", "DEFAULT_CRACK_INCLINATION_RAD", "CRACK_LEVELS_PCT", "PITTING_LEVELS_PCT",
    "FAULT_WORDS", "crack_max_c1_m", "ToothSection", "tooth_section", "y_at_radius_m",
    "CRACK_MIN_SECTION_FRACTION", "FaultClassForm", "FAULT_CLASS_FORMS", "has_physical_fault",
    "fault_from_class", "fault_class_form",
]

DEFAULT_PIT_DEPTH_M = 0.5e-3
#: Beyond the centre line the effective section is ``h - h_c2``, which vanishes where the tooth's half
#: thickness drops to ``h_c2`` (the paper's case 4: near the tip of a deep crack). The section is floored at
#: this fraction of the healthy thickness there, so the model stays finite (the paper: "A_x and I_x
#: approach their minimum values").
CRACK_MIN_SECTION_FRACTION = 0.05
DEFAULT_CRACK_INCLINATION_RAD = math.radians(45.0)
CRACK_LEVELS_PCT = (10.0, 30.0, 50.0, 70.0, 100.0)  # Table 3 (any level in (0, 100] is accepted)
PITTING_LEVELS_PCT = (30, 50, 80)                   # paper §3.3
FAULT_WORDS = ("healthy", "crack", "pitting", "broken", "double-crack")
_TABLE2_MODULE_M = 3.175e-3


@dataclass(frozen=True)
class FaultClassForm:
    """One fault class of the String-free form: its grammar word and what ``fault_severity`` means.

    ``levels``: the allowed ``fault_severity`` (%) other than 0; ``severity``: what such a value gives;
    ``zero``: what ``fault_severity`` = 0 gives, per preset (0 is the grammar's bare word).
    """

    word: str
    levels: str
    severity: str
    zero: str

    @property
    def description(self) -> str:
        """One line for an FMU Enumeration item."""
        if self.levels == "0":
            return f"{self.zero} (fault_severity 0)"
        return f"fault_severity {self.levels}: {self.severity}; 0: {self.zero}"


#: The String-free form of a fault, one row per word of :data:`FAULT_WORDS` (GearPair.fmu's
#: Enumeration ``fault_class`` = row index + 1; 0 there means "the String parameter ``fault``"), with
#: ``fault_severity`` (%) and ``fault_tooth`` = t. ``fault_severity`` 0 is always the grammar's bare
#: word: the preset's own physical fault where it defines one (preset rig: ``RIG_FAULTS_PAPER``),
#: refused where it defines none (table2). :func:`fault_from_class` applies it.
FAULT_CLASS_FORMS = (
    FaultClassForm("healthy", "0", "", "no fault (fault_tooth ignored)"),
    FaultClassForm("crack", "in (0, 100] %", "root crack of that level on tooth t (crack:<pct>@t)",
                   "rig: the rig's physical crack on tooth t (crack@t, 0.2 mm normal to the centre line); "
                   "table2: none, refused"),
    FaultClassForm("pitting", "30 | 50 | 80 %", "the paper's pitting of that level on tooth t (pitting:<pct>@t)",
                   "rig: the rig's physical pitting on tooth t (pitting@t, pits 4/2/4 mm x 2 mm x 1 mm "
                   "at the tip); table2: none, refused"),
    FaultClassForm("broken", "0", "", "tooth t removed, any preset (broken@t)"),
    FaultClassForm("double-crack", "in (0, 100] %",
                   "cracks of that level on teeth t and t + 2 (double-crack:<pct>@t)",
                   "rig: the rig's physical double crack on teeth t and t + 2 (double-crack@t); "
                   "table2: none, refused"),
)
assert tuple(f.word for f in FAULT_CLASS_FORMS) == FAULT_WORDS


def _err(name: str, allowed: str, value) -> ValueError:
    return ValueError(f"{name} must be {allowed}, got {value!r}")


# ---- fault dataclasses ----------------------------------------------------------------------------
@dataclass(frozen=True)
class RootCrack:
    """Straight root crack on pinion tooth ``tooth``.

    Parameters
    ----------
    tooth : int
        Pinion tooth index.
    c1_m : float
        Crack length up to the tooth centre line (m), in (0, c1max].
    c2_m : float
        Crack length beyond the centre line (m), >= 0; only when ``c1_m`` reaches the centre line.
    inclination_rad : float
        Angle between crack and tooth centre line (rad), in (0, pi/2]; 45 deg in Table 3, 90 deg for
        the rig's crack "normal to the centre line" (the paper's "angle 0 deg").
    start_y_m : float or None
        Centre-line coordinate (m, from the gear centre) of the crack mouth on the loaded flank.
        None (default): the root section (``Rr cos alpha3``), as in Tian's model.
    """

    tooth: int
    c1_m: float
    c2_m: float = 0.0
    inclination_rad: float = DEFAULT_CRACK_INCLINATION_RAD
    start_y_m: float | None = None
    kind = "crack"


@dataclass(frozen=True)
class BrokenTooth:
    """Pinion tooth ``tooth`` is missing: its pair carries no load."""

    tooth: int
    kind = "broken"


@dataclass(frozen=True)
class CircularPit:
    """``count`` equal circular pits side by side along the face, centred at ``y_m``.

    ``y_m`` is the centre-line coordinate (m, from the gear centre) of the pit centres; ``radius_m``
    the pit radius (m); ``depth_m`` the depth into the loaded flank (m).
    Width removed at section y: ``dL = count * 2 sqrt(r^2 - (y - y_m)^2)``.
    """

    y_m: float
    radius_m: float
    depth_m: float = DEFAULT_PIT_DEPTH_M
    count: int = 1

    def width_removed_m(self, y):
        y = np.asarray(y, dtype=float)
        q = np.clip(self.radius_m ** 2 - (y - self.y_m) ** 2, 0.0, None)
        return self.count * 2.0 * np.sqrt(q)

    @property
    def y_range_m(self) -> tuple[float, float]:
        return (self.y_m - self.radius_m, self.y_m + self.radius_m)


@dataclass(frozen=True)
class RectangularPit:
    """A rectangular pit: ``face_length_m`` along the face over sections ``y_min_m..y_max_m``."""

    y_min_m: float
    y_max_m: float
    face_length_m: float
    depth_m: float

    def width_removed_m(self, y):
        y = np.asarray(y, dtype=float)
        return np.where((y >= self.y_min_m) & (y <= self.y_max_m), self.face_length_m, 0.0)

    @property
    def y_range_m(self) -> tuple[float, float]:
        return (self.y_min_m, self.y_max_m)


@dataclass(frozen=True)
class Pitting:
    """Surface pitting on pinion tooth ``tooth``: a tuple of :class:`CircularPit` / :class:`RectangularPit`."""

    tooth: int
    pits: tuple
    kind = "pitting"


_KINDS = (RootCrack, BrokenTooth, Pitting)


@dataclass(frozen=True)
class FaultSet:
    """Faults on distinct pinion teeth. ``FaultSet(())`` is the healthy pair.

    Attributes
    ----------
    faults : tuple
        :class:`RootCrack`, :class:`BrokenTooth` and :class:`Pitting` entries, one per tooth.
    label : str
        Short human-readable name (e.g. ``"crack:50@3"``).
    """

    faults: tuple = ()
    label: str = "healthy"

    def __post_init__(self) -> None:
        object.__setattr__(self, "faults", tuple(self.faults))
        teeth = [f.tooth for f in self.faults]
        for f in self.faults:
            if not isinstance(f, _KINDS):
                raise _err("fault", "a RootCrack, BrokenTooth or Pitting", f)
            if int(f.tooth) != f.tooth or f.tooth < 0:
                raise _err("tooth", "a non-negative integer", f.tooth)
        if len(set(teeth)) != len(teeth):
            raise _err("tooth", "different for each fault (one fault per tooth)", teeth)

    @property
    def is_healthy(self) -> bool:
        return not self.faults

    def by_tooth(self) -> dict[int, object]:
        return {f.tooth: f for f in self.faults}

    def validate(self, pair: GearPair) -> "FaultSet":
        """Check every fault against the pair's geometry; raise ValueError naming what is wrong."""
        z1 = pair.pinion.teeth
        for f in self.faults:
            if not 0 <= f.tooth < z1:
                raise _err("tooth", f"in [0, {z1 - 1}] (pinion teeth)", f.tooth)
            if isinstance(f, (RootCrack, Pitting)):
                tooth_section(pair.pinion, f)  # validates
        return self

    def to_dict(self) -> dict:
        """The JSON schema of ``docs/faults.md`` (mm, degrees)."""
        out = []
        for f in self.faults:
            if isinstance(f, BrokenTooth):
                out.append({"type": "broken", "tooth": f.tooth})
            elif isinstance(f, RootCrack):
                d = {"type": "crack", "tooth": f.tooth, "c1_mm": f.c1_m * 1e3, "c2_mm": f.c2_m * 1e3,
                     "inclination_deg": math.degrees(f.inclination_rad)}
                if f.start_y_m is not None:
                    d["start_y_mm"] = f.start_y_m * 1e3
                out.append(d)
            else:
                pits = []
                for p in f.pits:
                    if isinstance(p, CircularPit):
                        pits.append({"shape": "circular", "center_y_mm": p.y_m * 1e3,
                                     "radius_mm": p.radius_m * 1e3, "depth_mm": p.depth_m * 1e3,
                                     "count": p.count})
                    else:
                        pits.append({"shape": "rectangular", "y_min_mm": p.y_min_m * 1e3,
                                     "y_max_mm": p.y_max_m * 1e3, "face_length_mm": p.face_length_m * 1e3,
                                     "depth_mm": p.depth_m * 1e3})
                out.append({"type": "pitting", "tooth": f.tooth, "pits": pits})
        return {"faults": out}


# ---- the effective tooth section under a fault ------------------------------------------------------
class ToothSection:
    """Effective section area and inertia of one faulted pinion tooth, as functions of ``y``.

    ``y`` is the centre-line coordinate of the section (m, from the gear centre); ``h`` the healthy
    half thickness of that section (m). Healthy: ``A = 2 h L``, ``I = (2/3) h^3 L``.
    Constructing the object validates the fault against the tooth.
    """

    def __init__(self, gear: GearGeometry, fault) -> None:
        self.gear = gear
        self.fault = fault
        self.width_m = gear.width_m
        y_root = gear.root_section_y_m
        y_tip = float(gear.profile_y_m(gear.tip_alpha_rad))
        self._breaks: list[float] = []
        self.kind = "crack" if isinstance(fault, RootCrack) else "pitting"
        if isinstance(fault, RootCrack):
            self._init_crack(fault, y_root, y_tip)
        elif isinstance(fault, Pitting):
            self._init_pitting(fault, y_root, y_tip)
        else:
            raise _err("fault", "a RootCrack or Pitting", fault)

    # -- crack
    def _init_crack(self, f: RootCrack, y_root: float, y_tip: float) -> None:
        g = self.gear
        if not (0 < f.inclination_rad <= math.pi / 2 + 1e-12):
            raise _err("inclination_rad", "in (0, pi/2] rad (0-90 deg from the centre line)", f.inclination_rad)
        y_start = y_root if f.start_y_m is None else float(f.start_y_m)
        if not (y_root - 1e-12 <= y_start < y_tip):
            raise _err("start_y_m", f"in [{y_root:.6g}, {y_tip:.6g}) m (root section to tip)", f.start_y_m)
        h_start = g.half_thickness_at_y_m(y_start)
        s = math.sin(f.inclination_rad)
        c1max = h_start / s
        if not (0 < f.c1_m <= c1max * (1 + 1e-9)):
            raise _err("c1_m", f"in (0, {c1max:.6g}] m (crack up to the centre line)", f.c1_m)
        if f.c2_m < 0 or f.c2_m > c1max * (1 - 1e-9):
            raise _err("c2_m", f"in [0, {c1max:.6g}) m (shorter than the crack's mirror path; longer is a broken tooth)", f.c2_m)
        if f.c2_m > 0 and f.c1_m < c1max * (1 - 1e-6):
            raise _err("c1_m", f"equal to c1max = {c1max:.6g} m when c2_m > 0 (crack reaches the centre line first)", f.c1_m)
        if f.c2_m > 0:
            self.h_crack_m = -f.c2_m * s
        else:
            self.h_crack_m = h_start - f.c1_m * s
        length = f.c1_m + f.c2_m
        self.y_crack_tip_m = y_start - length * math.cos(f.inclination_rad)
        self.kind = "crack"
        # kink where the profile's half thickness equals h_c (above it the flank lies inside the crack line)
        if self.h_crack_m > 0:
            y_level = self._y_where_half_thickness(self.h_crack_m, y_root, y_tip)
            if y_level is not None:
                self._breaks.append(y_level)
        if self.h_crack_m < 0:  # where h + h_c reaches the floor 2 f h
            f2 = 2.0 * CRACK_MIN_SECTION_FRACTION
            y_floor = self._y_where_half_thickness(-self.h_crack_m / (1.0 - f2), y_root, y_tip)
            if y_floor is not None:
                self._breaks.append(y_floor)
        if y_root < self.y_crack_tip_m < y_tip:
            self._breaks.append(self.y_crack_tip_m)

    def _y_where_half_thickness(self, h: float, y_root: float, y_tip: float):
        from .roots import brentq

        g = self.gear
        a_lo, a_hi = g.tip_alpha_rad, g.alpha_root_rad
        f = lambda a: float(g.profile_half_thickness_m(a)) - h  # noqa: E731
        if f(a_lo) >= 0 or f(a_hi) <= 0:
            return None
        a = brentq(f, a_lo, a_hi, xtol=1e-15)
        return float(g.profile_y_m(a))

    # -- pitting
    def _init_pitting(self, f: Pitting, y_root: float, y_tip: float) -> None:
        g = self.gear
        if not f.pits:
            raise _err("pits", "a non-empty list", f.pits)
        for p in f.pits:
            lo, hi = p.y_range_m
            if isinstance(p, CircularPit):
                if not p.radius_m > 0:
                    raise _err("radius_m", "> 0 m", p.radius_m)
                if int(p.count) != p.count or p.count < 1:
                    raise _err("count", "an integer >= 1", p.count)
            else:
                if not (p.face_length_m > 0 and hi > lo):
                    raise _err("face_length_m / y range", "> 0", (p.face_length_m, lo, hi))
            if lo < y_root - 1e-12 or hi > y_tip + 1e-12:
                raise _err("pit y range", f"inside the tooth, [{y_root * 1e3:.4g}, {y_tip * 1e3:.4g}] mm",
                           (round(lo * 1e3, 4), round(hi * 1e3, 4)))
            yc = 0.5 * (lo + hi)
            full = 2.0 * g.half_thickness_at_y_m(yc)
            if not (0 < p.depth_m < full):
                raise _err("depth_m", f"in (0, {full:.6g}) m (less than the tooth thickness at the pit centre)",
                           p.depth_m)
            self._breaks += [lo, yc, hi]
        ys = np.linspace(y_root, y_tip, 2001)
        ys = np.union1d(ys, [b for b in self._breaks])
        dl = self.width_removed_m(ys)
        if np.max(dl) >= self.width_m:
            raise _err("pit face coverage", f"< face width {self.width_m * 1e3:.4g} mm at every section",
                       round(float(np.max(dl)) * 1e3, 4))
        self.kind = "pitting"

    def width_removed_m(self, y):
        y = np.asarray(y, dtype=float)
        if self.kind != "pitting":
            return np.zeros_like(y)
        return sum(p.width_removed_m(y) for p in self.fault.pits)

    @property
    def breakpoints_y_m(self) -> list[float]:
        """Section coordinates (m) where A or I is not smooth (integration cell boundaries)."""
        return sorted(self._breaks)

    def area_inertia(self, y, h):
        """Effective ``(A m^2, I m^4)`` at sections ``y`` (m) with healthy half thickness ``h`` (m)."""
        y = np.asarray(y, dtype=float)
        h = np.asarray(h, dtype=float)
        L = self.width_m
        if self.kind == "crack":
            cracked = y >= self.y_crack_tip_m
            t_cracked = np.maximum(h + np.minimum(h, self.h_crack_m), 2.0 * CRACK_MIN_SECTION_FRACTION * h)
            t = np.where(cracked, t_cracked, 2.0 * h)
            return t * L, t ** 3 * L / 12.0
        # pitting (the paper's eqs. 41-43): every pit removes a dL x hp rectangle at the loaded surface (hp
        # capped at the local thickness 2h: a pit deeper than the tooth goes through it). All the pits
        # crossing a section are removed together and the inertia is taken about the remaining
        # section's own centroid: I' = I - sum(dL hp^3/12 + dA e^2) - (sum dA e)^2 / (A - sum dA),
        # e = h - hp/2 the removed rectangle's offset from the healthy centre line. For one pit this
        # is the paper's dI = dL hp^3/12 + A dA e^2 / (A - dA); pits side by side along the face are
        # NOT independent (three pits removed one by one would each shift the centroid alone).
        area = 2.0 * h * L
        inertia = (2.0 / 3.0) * h ** 3 * L
        d_area = np.zeros_like(y)
        d_first = np.zeros_like(y)     # first moment of the removed area about the healthy centre line
        d_second = np.zeros_like(y)    # its second moment about that line
        for p in self.fault.pits:
            dl = p.width_removed_m(y)
            hp = np.minimum(p.depth_m, 2.0 * h)
            da = dl * hp
            e = h - hp / 2.0
            d_area = d_area + da
            d_first = d_first + da * e
            d_second = d_second + dl * hp ** 3 / 12.0 + da * e ** 2
        rest = area - d_area
        shift = np.where(d_area > 0, d_first ** 2 / np.maximum(rest, 1e-300), 0.0)
        return rest, inertia - d_second - shift


@functools.lru_cache(maxsize=256)
def tooth_section(gear: GearGeometry, fault) -> ToothSection:
    """Cached :class:`ToothSection` of ``fault`` (a RootCrack or Pitting) on ``gear`` (validates it)."""
    return ToothSection(gear, fault)


# ---- constructors for the named levels ------------------------------------------------------------
def crack_max_c1_m(gear: GearGeometry, inclination_rad: float = DEFAULT_CRACK_INCLINATION_RAD) -> float:
    """c1max (m): crack length from the root section to the centre line, ``h_root / sin v``."""
    return gear.root_half_thickness_m / math.sin(inclination_rad)


def table3_crack(gear: GearGeometry, percent: float, tooth: int = 0,
                 inclination_rad: float = DEFAULT_CRACK_INCLINATION_RAD):
    """Crack at ``percent`` of the full path ``2 c1max`` (Table 3's reading); 100 % is a broken tooth."""
    if not (isinstance(percent, (int, float)) and 0 < percent <= 100):
        raise _err("crack level", "in (0, 100] %", percent)
    if percent >= 100:
        return BrokenTooth(tooth)
    c1max = crack_max_c1_m(gear, inclination_rad)
    path = 2.0 * c1max * percent / 100.0
    c1 = min(path, c1max)
    return RootCrack(tooth=tooth, c1_m=c1, c2_m=max(path - c1max, 0.0), inclination_rad=inclination_rad)


def y_at_radius_m(gear: GearGeometry, radius_m: float) -> float:
    """Centre-line coordinate (m) of the section through the flank point at ``radius_m``."""
    rb = gear.base_radius_m
    if radius_m <= rb:
        return radius_m * math.cos(gear.alpha2_rad)  # on the straight segment: approximately
    a = gear.alpha2_rad - math.sqrt((radius_m / rb) ** 2 - 1.0)
    return float(gear.profile_y_m(a))


def seed_pitting(gear: GearGeometry, percent: int, tooth: int = 0,
                 depth_m: float | None = None) -> Pitting:
    """The paper's circular-pitting levels (30/50/80 %), scaled by module / 3.175 mm."""
    if percent not in PITTING_LEVELS_PCT:
        raise _err("pitting level", f"one of {', '.join(map(str, PITTING_LEVELS_PCT))} %", percent)
    k = gear.module_m / _TABLE2_MODULE_M
    r = 1.0e-3 * k
    depth = (DEFAULT_PIT_DEPTH_M * k) if depth_m is None else depth_m
    y_pitch = y_at_radius_m(gear, gear.pitch_radius_m)
    pits = [CircularPit(y_m=y_pitch, radius_m=r, depth_m=depth, count=4 if percent == 30 else 7)]
    if percent == 80:
        y2 = y_at_radius_m(gear, gear.pitch_radius_m + 1.5e-3 * k)
        pits.append(CircularPit(y_m=y2, radius_m=r, depth_m=depth, count=5))
    return Pitting(tooth=tooth, pits=tuple(pits))


def rig_fault(word: str, gear: GearGeometry, tooth: int = 0) -> tuple:
    """The rig's physical fault named ``word`` (crack, double-crack, broken, pitting) as fault objects."""
    d = RIG_FAULTS_PAPER[word]
    z = gear.teeth
    if word == "broken":
        return (BrokenTooth(tooth),)
    if word in ("crack", "double-crack"):
        inc = math.radians(d["inclination_from_centre_line_deg"])
        mk = lambda t: RootCrack(tooth=t, c1_m=d["length_mm"] * 1e-3, c2_m=0.0, inclination_rad=inc)  # noqa: E731
        if word == "crack":
            return (mk(tooth),)
        return (mk(tooth), mk((tooth + d["tooth_spacing"]) % z))
    # pitting: three rectangular pits side by side along the face, the top 2 mm of the tooth
    top_r = gear.tip_radius_m - d["top_below_tip_mm"] * 1e-3
    y_hi = y_at_radius_m(gear, top_r)
    y_lo = y_at_radius_m(gear, top_r - d["radial_extent_mm"] * 1e-3)
    pits = tuple(RectangularPit(y_min_m=y_lo, y_max_m=y_hi, face_length_m=fl * 1e-3,
                                depth_m=d["depth_mm"] * 1e-3) for fl in d["face_lengths_mm"])
    return (Pitting(tooth=tooth, pits=pits),)


# ---- the String-free form ---------------------------------------------------------------------------
def has_physical_fault(word: str, preset: str | Preset) -> bool:
    """Whether the bare ``word`` (no level) names a fault of ``preset``: ``broken`` always, the rig's
    physical faults (``RIG_FAULTS_PAPER``) with preset rig; ``healthy`` is no fault and gives False."""
    if word == "broken":
        return True
    return get_preset(preset).name == "rig" and word in RIG_FAULTS_PAPER


def _level_text(pct: float) -> str:
    """The shortest text that reads back as exactly ``pct`` (``50`` for 50.0, full digits otherwise)."""
    short = f"{pct:g}"
    return short if float(short) == pct else repr(float(pct))


def fault_from_class(word: str, severity_pct: float = 0.0, tooth: int = 0) -> str:
    """The grammar's text of a String-free fault (:data:`FAULT_CLASS_FORMS`).

    Parameters
    ----------
    word : str
        The class, one of :data:`FAULT_WORDS`.
    severity_pct : float
        ``fault_severity`` (%): the level; 0 = the bare word (the preset's physical fault).
        Must be 0 for ``healthy`` and ``broken``.
    tooth : int
        ``fault_tooth``; ignored for ``healthy``, omitted from the text when 0 (the default tooth).

    Returns
    -------
    str
        ``healthy`` or ``<word>[:<level>][@<tooth>]``, the text the String parameter ``fault`` would
        hold: :func:`parse_fault` gives the same faults for both.

    Raises
    ------
    ValueError
        An unknown word, a negative or non-finite severity, or a severity for healthy / broken.
        Levels and teeth are checked by :func:`parse_fault` against the preset.

    Example
    -------
    >>> fault_from_class("crack", 0, 5), fault_from_class("double-crack", 50, 0)
    ('crack@5', 'double-crack:50')
    """
    if word not in FAULT_WORDS:
        raise _err("fault_class", f"one of {', '.join(FAULT_WORDS)}", word)
    if not (isinstance(severity_pct, (int, float)) and math.isfinite(severity_pct) and severity_pct >= 0):
        raise _err("fault_severity", "a finite percentage >= 0", severity_pct)
    form = FAULT_CLASS_FORMS[FAULT_WORDS.index(word)]
    if form.levels == "0" and severity_pct != 0:
        raise _err("fault_severity", f"0 for fault_class {word}", severity_pct)
    if word == "healthy":
        return word
    text = word if severity_pct == 0 else f"{word}:{_level_text(severity_pct)}"
    return text if int(tooth) == 0 else f"{text}@{int(tooth)}"


def fault_class_form(spec: str) -> tuple[str, float, int] | None:
    """The String-free form ``(word, severity_pct, tooth)`` of a grammar text; None for a JSON object
    text (no String-free form). The inverse of :func:`fault_from_class`.

    Raises
    ------
    ValueError
        Not a text of the grammar (unknown word, a level or tooth that is not a number).
    """
    if not isinstance(spec, str):
        raise _err("fault", "a string", spec)
    text = spec.strip()
    if text.startswith("{"):
        return None
    word, at, tooth_txt = text.partition("@")
    tooth = _grammar_tooth(spec, tooth_txt, None) if at else 0
    word, colon, level_txt = word.partition(":")
    word = word.strip().lower()
    if word not in FAULT_WORDS:
        raise _err("fault", f"one of {', '.join(FAULT_WORDS)} (optionally :<percent> and @<tooth>) "
                   "or a JSON object", spec)
    level = _num(level_txt, f"{word} level") if colon else 0.0
    return word, level, tooth


# ---- parsing ---------------------------------------------------------------------------------------
#: the ASCII characters of str.isspace: the blanks a tooth text may have around its digits (the native
#: parser, gearte_native/GearPair/faults.c, reads ASCII only)
_ASCII_BLANKS = " \t\n\r\x0b\x0c\x1c\x1d\x1e\x1f"


def _grammar_tooth(spec: str, text: str, z1: int | None) -> int:
    """The tooth index ``text`` (what follows ``@`` in the grammar text ``spec``): ASCII decimal
    digits with blanks around them, in [0, z1 - 1] (``z1`` the pinion's teeth; None: no upper bound).
    Anything else (empty, a sign, a decimal point, letters, other digits) is refused naming ``spec``."""
    digits = text.strip(_ASCII_BLANKS)
    ok = digits.isascii() and digits.isdigit()
    # (compared as text beyond 9 digits: no int() of thousands of digits)
    t = int(digits) if ok and len(digits.lstrip("0")) <= 9 else None
    if ok and t is not None and (z1 is None or t < z1):
        return t
    allowed = "a non-negative integer" if z1 is None else f"an integer in [0, {z1 - 1}] (pinion teeth)"
    raise _err("fault", f"<fault>@<tooth> with the tooth {allowed}", spec)


def _json_tooth(value, where: str, z1: int) -> int:
    """A JSON fault's ``tooth``: an integer (not a bool) in [0, z1 - 1]."""
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < z1:
        return value
    raise _err(where, f"an integer in [0, {z1 - 1}] (pinion teeth)", value)


def _num(text: str, name: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _err(name, "a number (percent)", text) from None
    if not math.isfinite(v):
        raise _err(name, "a finite number (percent)", text)
    return v


def faults_from_dict(obj: dict, preset: str | Preset = "table2") -> FaultSet:
    """Build a :class:`FaultSet` from the JSON schema of ``docs/faults.md`` (mm, degrees)."""
    p = get_preset(preset)
    g = p.pair.pinion
    if not isinstance(obj, dict) or not isinstance(obj.get("faults", None), list):
        raise _err("fault JSON", 'an object {"faults": [...]}', obj)
    out = []
    for i, e in enumerate(obj["faults"]):
        if not isinstance(e, dict):
            raise _err(f"faults[{i}]", "an object", e)
        kind = e.get("type")
        tooth = _json_tooth(e.get("tooth", 0), f"faults[{i}].tooth", g.teeth)
        if kind == "broken":
            out.append(BrokenTooth(tooth))
        elif kind == "crack":
            if "level_pct" in e:
                out.append(table3_crack(g, float(e["level_pct"]), tooth,
                                        math.radians(float(e.get("inclination_deg", 45.0)))))
                continue
            start = e.get("start_y_mm")
            if start is None and "start_radius_mm" in e:
                start = y_at_radius_m(g, float(e["start_radius_mm"]) * 1e-3) * 1e3
            out.append(RootCrack(tooth=tooth, c1_m=float(e["c1_mm"]) * 1e-3,
                                 c2_m=float(e.get("c2_mm", 0.0)) * 1e-3,
                                 inclination_rad=math.radians(float(e.get("inclination_deg", 45.0))),
                                 start_y_m=None if start is None else float(start) * 1e-3))
        elif kind == "pitting":
            if "level_pct" in e:
                depth = e.get("depth_mm")
                out.append(seed_pitting(g, int(e["level_pct"]), tooth,
                                        None if depth is None else float(depth) * 1e-3))
                continue
            pits = []
            for j, q in enumerate(e.get("pits", [])):
                shape = q.get("shape", "circular")
                if "center_y_mm" in q:
                    yc = float(q["center_y_mm"]) * 1e-3
                elif "center_radius_mm" in q:
                    yc = y_at_radius_m(g, float(q["center_radius_mm"]) * 1e-3)
                else:
                    yc = None
                if shape == "circular":
                    yc = y_at_radius_m(g, g.pitch_radius_m) if yc is None else yc
                    pits.append(CircularPit(y_m=yc, radius_m=float(q["radius_mm"]) * 1e-3,
                                            depth_m=float(q.get("depth_mm", DEFAULT_PIT_DEPTH_M * 1e3)) * 1e-3,
                                            count=int(q.get("count", 1))))
                elif shape == "rectangular":
                    ext = float(q["radial_extent_mm"]) * 1e-3 if "radial_extent_mm" in q else None
                    if "y_min_mm" in q:
                        lo, hi = float(q["y_min_mm"]) * 1e-3, float(q["y_max_mm"]) * 1e-3
                    else:
                        if ext is None:
                            raise _err(f"faults[{i}].pits[{j}].radial_extent_mm", "given (mm)", None)
                        if yc is None:  # default: the top of the tooth
                            top = y_at_radius_m(g, g.tip_radius_m)
                            lo, hi = y_at_radius_m(g, g.tip_radius_m - ext), top
                        else:
                            lo, hi = yc - ext / 2, yc + ext / 2
                    pits.append(RectangularPit(y_min_m=lo, y_max_m=hi,
                                               face_length_m=float(q["face_length_mm"]) * 1e-3,
                                               depth_m=float(q["depth_mm"]) * 1e-3))
                else:
                    raise _err(f"faults[{i}].pits[{j}].shape", "circular or rectangular", shape)
            out.append(Pitting(tooth=tooth, pits=tuple(pits)))
        else:
            raise _err(f"faults[{i}].type", "one of crack, pitting, broken", kind)
    label = obj.get("label") or "custom"
    return FaultSet(tuple(out), label=str(label)).validate(p.pair)


def parse_fault(spec: str | FaultSet | dict, preset: str | Preset = "table2") -> FaultSet:
    """Parse a fault description into a validated :class:`FaultSet` for ``preset``.

    Parameters
    ----------
    spec : str, dict or FaultSet
        ``healthy``, ``crack:<pct>``, ``pitting:<30|50|80>``, ``broken``, ``double-crack:<pct>``, each
        with optional ``@<tooth>`` (default 0); for preset ``rig`` the bare words ``crack``,
        ``pitting``, ``double-crack``, ``broken`` are the rig's physical faults; or a JSON object
        text / dict (``docs/faults.md``).
    preset : str or Preset
        ``"table2"`` or ``"rig"``.

    Raises
    ------
    ValueError
        Unknown word, level out of range, tooth index out of range, fault not fitting the tooth.
    """
    p = get_preset(preset)
    pair = p.pair
    g = pair.pinion
    if isinstance(spec, FaultSet):
        return spec.validate(pair)
    if isinstance(spec, dict):
        return faults_from_dict(spec, p)
    if not isinstance(spec, str):
        raise _err("fault", "a string, dict or FaultSet", spec)
    text = spec.strip()
    if text.startswith("{"):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise _err("fault JSON", f"valid JSON ({exc.msg})", text[:60]) from None
        return faults_from_dict(obj, p)
    word, at, tooth_txt = text.partition("@")
    tooth = _grammar_tooth(spec, tooth_txt, g.teeth) if at else 0
    word, colon, level_txt = word.partition(":")
    word = word.strip().lower()
    if word not in FAULT_WORDS:
        raise _err("fault", f"one of {', '.join(FAULT_WORDS)} (optionally :<percent> and @<tooth>) "
                   "or a JSON object", spec)
    label = text
    if word == "healthy":
        if colon or at:
            raise _err("fault", "plain 'healthy' (no level or tooth)", spec)
        return FaultSet((), label="healthy")
    if word == "broken":
        if colon:
            raise _err("fault", "plain 'broken' (no level; a 100 % crack is 'crack:100')", spec)
        return FaultSet((BrokenTooth(tooth),), label=label).validate(pair)
    if not colon:
        if has_physical_fault(word, p):
            return FaultSet(rig_fault(word, g, tooth), label=label).validate(pair)
        raise _err(f"{word} level", f"given as {word}:<percent> for preset {p.name} "
                   "(bare words name the rig's physical faults, preset rig)", spec)
    level = _num(level_txt, f"{word} level")
    if word == "crack":
        return FaultSet((table3_crack(g, level, tooth),), label=label).validate(pair)
    if word == "double-crack":
        if not 0 < level <= 100:
            raise _err("double-crack level", "in (0, 100] %", level)
        other = (tooth + 2) % g.teeth
        a, b = table3_crack(g, level, tooth), table3_crack(g, level, other)
        return FaultSet((a, b), label=label).validate(pair)
    # pitting
    if level != int(level) or int(level) not in PITTING_LEVELS_PCT:
        raise _err("pitting level", f"one of {', '.join(map(str, PITTING_LEVELS_PCT))} %", level)
    return FaultSet((seed_pitting(g, int(level), tooth),), label=label).validate(pair)
