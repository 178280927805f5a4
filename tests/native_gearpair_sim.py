"""The native GearPair simulator (fmu_src/gearte_native/GearPair/simulator.c) through ctypes, on a model
view filled from Python's MeshModel and kernel.ModelKernel: so that the C simulator (tables, initialise,
step loop, outputs, state) is tested against GearPairSimulator on the same model before and apart from
the C model builder (pair_model.c). Not a test file: tests/test_native_gearpair.py uses it."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "fmu_src" / "gearte_native"
KERNEL_DIR = ROOT / "fmu_src" / "gearte_physics" / "_kernel"
N_CONFIGS = 17

_P = ctypes.c_void_p
_D = ctypes.c_double
_I = ctypes.c_int


def simulator_sources() -> list[Path]:
    """The C sources of the simulator library: the simulator, the tables' numerics, the kernel (with its
    initialisation entries) and the exact exponential the kernel and the tables share."""
    g = NATIVE / "GearPair"
    kernel = [KERNEL_DIR / f for f in ("step_kernel.c", "expm.c", "exact_step.c", "eigen.c", "linsolve.c")]
    return [g / "simulator.c"] + kernel


def build_library(out_dir: Path, extra=()) -> Path | None:
    """Compile the simulator library with the native build's flags into out_dir (None without gcc)."""
    if shutil.which("gcc") is None:
        return None
    out = Path(out_dir) / "libgearte_gpsim.so"
    if os.environ.get("GEARTE_SANITIZED_NATIVE"):     # under sanitize_check.sh: instrumented as its builds
        extra = ("-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                 "-fsanitize=float-cast-overflow", *extra)
    cmd = ["gcc", "-std=c99", "-O3", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared",
           "-fPIC", "-include", str(NATIVE / "src" / "glibc_compat.h"), f"-I{NATIVE / 'GearPair'}",
           f"-I{NATIVE / 'src'}", *extra, "-o", str(out), *map(str, simulator_sources()), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


class _GmMatrices(ctypes.Structure):
    _fields_ = [(f, _P) for f in ("A0 AK Af Afp Afg C_bearing C_obs seat_rows m_row md_row w_row scale").split()] \
        + [("beta_s", _D)]


class _GmLayout(ctypes.Structure):
    _fields_ = [(f, _I) for f in "n a_in va_in a_out va_out w0 n_obs n_obs_out two_way".split()]


class _View(ctypes.Structure):
    _fields_ = [("M", _P), ("mat", _P), ("lay", _P), ("obs_A", _P), ("obs_B", _P), ("seg_b", _P),
                ("seg_per_period", ctypes.c_int64), ("coef", (_P * 4) * N_CONFIGS)]


def load(path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    lib.gs_new.restype = _P
    lib.gs_new.argtypes = [_P, _D, _D, ctypes.c_char_p, ctypes.c_size_t]
    lib.gs_free.argtypes = [_P]
    lib.gs_initialise.argtypes = [_P, _D, _D, _D]
    lib.gs_step.argtypes = [_P, _D, _D, _D]
    lib.gs_outputs.argtypes = [_P, _P]
    lib.gs_state_size.restype = ctypes.c_size_t
    lib.gs_state_size.argtypes = [_P]
    lib.gs_get_state.argtypes = [_P, _P]
    lib.gs_check_state.argtypes = [_P, _P, ctypes.c_size_t]
    lib.gs_set_state.argtypes = [_P, _P, ctypes.c_size_t]
    lib.gs_message.restype = ctypes.c_char_p
    lib.gs_message.argtypes = [_P]
    lib.gs_time.restype = _D
    lib.gs_time.argtypes = [_P]
    lib.gs_config.argtypes = [_P]
    lib.gs_set_table_bound.argtypes = [_P, _D]
    lib.gs_table_stats.argtypes = [_P, _P]
    return lib


class NativeError(RuntimeError):
    pass


class CSimulator:
    """GearPairSimulator's API (initialise, step, output_values, get/check/set_state) on the C simulator."""

    def __init__(self, lib, params, step_s=1e-4, max_substep_angle_rad=0.02):
        from gearte_physics import dynamics
        from gearte_physics.kernel import ModelKernel
        from gearte_physics.mesh_model import BACK

        self.lib = lib
        mm = params.model
        keep = self._keep = []

        def ptr(x, dtype=np.float64):
            a = np.ascontiguousarray(np.asarray(x, dtype=dtype))
            keep.append(a)
            return a.ctypes.data

        self._mk = ModelKernel(mm, dynamics._OMEGA_LIMIT, dynamics.THETA_LIMIT_RAD)
        mats = _GmMatrices()
        mats.A0, mats.AK, mats.Af, mats.Afp, mats.Afg = (ptr(m) for m in (mm.A0, mm.AK, mm.Af, mm.Afp, mm.Afg))
        mats.C_bearing = ptr(mm.C_bearing)
        mats.C_obs = ptr(mm.C_obs) if mm.n_obs else None
        mats.scale = ptr(mm.scale)
        mats.beta_s = mm.beta
        lay = _GmLayout()
        lay.n = mm.n
        lay.a_in, lay.va_in = (mm.A_IN, mm.VA_IN) if mm.flex_in else (-1, -1)
        lay.a_out, lay.va_out = (mm.A_OUT, mm.VA_OUT) if mm.flex_out else (-1, -1)
        lay.w0, lay.n_obs = mm.W0, mm.n_obs
        lay.two_way = int(bool(mm.two_way))
        view = _View()
        view.M = self._mk.ptr
        view.mat = ctypes.addressof(mats)
        view.lay = ctypes.addressof(lay)
        if mm.n_obs:
            Ah, Bh = params.observer[:2]
            view.obs_A, view.obs_B = ptr(Ah), ptr(Bh)
        view.seg_b = ptr([s[2] for s in mm.segments])
        view.seg_per_period = mm.seg_per_period
        for c in range(N_CONFIGS):
            nc = mm.node_coefficients(BACK if c == 16 else c)
            for q in range(4):
                view.coef[c][q] = ptr(np.concatenate([np.asarray(x[q], dtype=float) for x in nc]))
        self._structs = (mats, lay, view)
        msg = ctypes.create_string_buffer(512)
        h = lib.gs_new(ctypes.byref(view), step_s, max_substep_angle_rad, msg, 512)
        if not h:
            raise NativeError(msg.value.decode())
        self.h = h
        self._out = np.zeros(27)

    def __del__(self):
        h = getattr(self, "h", None)
        if h:
            self.lib.gs_free(h)
            self.h = None

    def _check(self, rc):
        if rc:
            raise NativeError(self.lib.gs_message(self.h).decode())

    def initialise(self, omega_in_rad_s, tau_in_Nm, tau_load_Nm):
        self._check(self.lib.gs_initialise(self.h, omega_in_rad_s, tau_in_Nm, tau_load_Nm))

    def step(self, tau_in_Nm, tau_load_Nm, h_s):
        self._check(self.lib.gs_step(self.h, tau_in_Nm, tau_load_Nm, h_s))

    def output_values(self):
        self._check(self.lib.gs_outputs(self.h, self._out.ctypes.data))
        return self._out.tolist()

    def get_state(self):
        s = np.zeros(self.lib.gs_state_size(self.h))
        self._check(self.lib.gs_get_state(self.h, s.ctypes.data))
        return s

    def check_state(self, s):
        s = np.ascontiguousarray(s, dtype=float)
        self._check(self.lib.gs_check_state(self.h, s.ctypes.data, s.size))

    def set_state(self, s):
        s = np.ascontiguousarray(s, dtype=float)
        self._check(self.lib.gs_set_state(self.h, s.ctypes.data, s.size))

    def set_table_bound(self, bytes_):
        """The byte bound of the simulator's tables (simulator.h GS_TABLE_BOUND_BYTES unless set)."""
        self._check(self.lib.gs_set_table_bound(self.h, bytes_))

    def table_stats(self) -> dict:
        """gs_table_stats: the tables' resident estimate, the bound, Tables alive, built, evicted, in use."""
        v = np.zeros(6)
        self.lib.gs_table_stats(self.h, v.ctypes.data)
        return dict(zip(("bytes", "bound", "alive", "builds", "evictions", "in_use_bytes"), v.tolist()))

    @property
    def time_s(self):
        return self.lib.gs_time(self.h)

    @property
    def contact_config(self):
        return self.lib.gs_config(self.h)

    def record(self, tau_in_Nm, tau_load_Nm, n_steps, h_s):
        rows = [self.output_values()]
        for _ in range(int(n_steps)):
            self.step(tau_in_Nm, tau_load_Nm, h_s)
            rows.append(self.output_values())
        return np.array(rows)
