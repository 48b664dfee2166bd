"""ctypes harness for fmus/native/src/escmrac_core.c: compile it with the system C compiler
(or `python -m ziglang cc`) and drive it beside the Python controller."""

from __future__ import annotations

import ctypes
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from escmrac.controllers.escmrac import EscMracSettings
from escmrac.fmus.hil.protocol import REASONS  # the order of the C counters' rejected[] (hil_constants.h)
from escmrac.fmus.toolchain import compilers

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "fmus" / "native" / "src"
RESOURCES = ROOT / "ssp" / "resources"
D10 = ctypes.c_double * 10


def c_compiler() -> list[str] | None:
    """The project's first C compiler (`escmrac.fmus.toolchain.compilers`), or None."""
    found = compilers.c_compilers()
    return found[0] if found else None


def compile_shared(sources, out: Path, include=(SRC,)) -> Path:
    cc = c_compiler()
    if cc is None:
        raise RuntimeError("no C compiler: install one (cc) or the ziglang package")
    cmd = [
        *cc,
        "-std=c99",
        "-O2",
        "-ffp-contract=off",
        "-fPIC",
        "-shared",
        "-Wall",
        "-Werror",
        *(f"-I{d}" for d in include),
        "-o",
        str(out),
        *map(str, sources),
        "-lm",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr}")
    return out


class Settings(ctypes.Structure):
    _fields_ = [
        ("h", ctypes.c_double),
        ("mimo", ctypes.c_int),
        ("adapt", ctypes.c_int),
        ("auto_phi", ctypes.c_int),
        ("distinct_loops", ctypes.c_int),
        ("omega", D10),
        ("c", D10),
        ("g", D10),
        ("d", D10),
        ("phi", D10),
        ("a_hat_start", D10),
        ("beta", ctypes.c_double * 8),
        ("q", ctypes.c_double * 4),
        ("u_max", ctypes.c_double),
        ("j_max", ctypes.c_double),
        ("a_hat_max", ctypes.c_double),
        ("pd_kp", ctypes.c_double * 2),
        ("pd_kd", ctypes.c_double * 2),
    ]


class Output(ctypes.Structure):
    _fields_ = [
        ("u", ctypes.c_double * 2),
        ("cost", ctypes.c_double),
        ("a_hat", D10),
        ("e", ctypes.c_double * 4),
        ("alarm", ctypes.c_int),
    ]


class Core:
    """One EscCore instance (its memory is a ctypes buffer of sizeof(EscCore), asked from C)."""

    def __init__(self, lib, settings: EscMracSettings):
        self.lib = lib
        s = Settings()
        s.h, s.mimo, s.adapt, s.auto_phi = (
            settings.h,
            int(settings.mimo),
            int(settings.adapt),
            int(settings.phi is None),
        )
        s.distinct_loops = int(settings.distinct_loops)
        for name in ("omega", "c", "g", "d", "a_hat_start", "beta", "q", "pd_kp", "pd_kd"):
            getattr(s, name)[:] = [float(v) for v in np.asarray(getattr(settings, name), float)]
        if settings.phi is not None:
            s.phi[:] = [float(v) for v in settings.phi]
        s.u_max, s.j_max, s.a_hat_max = settings.u_max, settings.j_max, settings.a_hat_max
        self.buf = ctypes.create_string_buffer(lib.esc_core_size())
        msg = ctypes.create_string_buffer(512)
        if lib.esc_core_init(self.buf, ctypes.byref(s), msg, 512):
            raise ValueError(msg.value.decode())
        self.out = Output()

    def _call(self, fn, state, ref_state, ref_acc):
        fn(
            self.buf,
            (ctypes.c_double * 4)(*state),
            (ctypes.c_double * 4)(*ref_state),
            (ctypes.c_double * 2)(*ref_acc),
            ctypes.byref(self.out),
        )
        o = self.out
        return np.array(o.u[:]), o.cost, np.array(o.a_hat[:]), int(o.alarm), np.array(o.e[:])

    def step(self, state, ref_state, ref_acc):
        return self._call(self.lib.esc_core_step, state, ref_state, ref_acc)

    def output(self, state, ref_state, ref_acc):
        return self._call(self.lib.esc_core_output, state, ref_state, ref_acc)


def load(tmp_dir: Path):
    """The core as a ctypes library (plus esc_core_size, compiled from a one-line shim)."""
    shim = tmp_dir / "size_shim.c"
    shim.write_text('#include "escmrac_core.h"\nsize_t esc_core_size(void) { return sizeof(EscCore); }\n')
    lib = ctypes.CDLL(str(compile_shared([SRC / "escmrac_core.c", shim], tmp_dir / "escmrac_core.so")))
    lib.esc_core_size.restype = ctypes.c_size_t
    lib.esc_core_init.restype = ctypes.c_int
    lib.esc_demodulation_phases.restype = ctypes.c_int
    return lib


def parameter_set(name: str) -> dict:
    """{parameter: value} of ssp/resources/EscMracController.<name>.ssv."""
    ns = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
    values = {}
    for p in ET.parse(RESOURCES / f"EscMracController.{name}.ssv").getroot().iter(f"{ns}Parameter"):
        (typed,) = list(p)
        raw = typed.get("value")
        tag = typed.tag.removeprefix(ns)
        values[p.get("name")] = raw == "true" if tag == "Boolean" else float(raw)
    return values


def settings_from_parameters(values: dict, h: float = 1e-3) -> EscMracSettings:
    """EscMracSettings as the FMU slave builds them (fmus/slaves/escmrac_controller.py build())."""
    s = EscMracSettings()

    def arr(name, n=10, first=0):
        return np.array([values[f"{name}[{j}]"] for j in range(first, first + n)], float)

    s.h = h
    s.mimo = bool(values.get("mimo", True))
    for name in ("omega", "c", "g", "d", "a_hat_start"):
        if f"{name}[0]" in values:
            setattr(s, name, arr(name))
    s.phi = None if values.get("auto_phi", True) else arr("phi")
    if "beta[0]" in values:
        s.beta = arr("beta", 8)
    if "q[1]" in values:
        s.q = arr("q", 4, 1)
    for name in ("u_max", "j_max", "a_hat_max"):
        if name in values:
            setattr(s, name, float(values[name]))
    s.adapt = bool(values.get("adapt", True))
    s.distinct_loops = bool(values.get("distinct_loops", False))
    if "pd_kp[1]" in values:
        s.pd_kp = tuple(arr("pd_kp", 2, 1))
        s.pd_kd = tuple(arr("pd_kd", 2, 1))
    return s


# -- the HIL protocol and link (fmus/native/src/hil_protocol.c, hil_link.c) ---------------------


class HilCommand(ctypes.Structure):
    _fields_ = [
        ("session", ctypes.c_uint32),
        ("seq", ctypes.c_uint32),
        ("t", ctypes.c_double),
        ("u1", ctypes.c_double),
        ("u2", ctypes.c_double),
        ("flags", ctypes.c_uint32),
    ]


class HilState(ctypes.Structure):
    _fields_ = [
        ("session", ctypes.c_uint32),
        ("seq", ctypes.c_uint32),
        *[(n, ctypes.c_double) for n in ("device_time", "x1", "v1", "x2", "v2", "f1", "f2")],
        ("status", ctypes.c_uint32),
        ("rejected", ctypes.c_uint32),
    ]


class HilCounters(ctypes.Structure):
    _fields_ = [
        ("accepted", ctypes.c_ulong),
        ("retries", ctypes.c_ulong),
        ("gaps", ctypes.c_ulong),
        ("rejected", ctypes.c_ulong * len(REASONS)),
    ]


def load_hil(tmp_dir: Path):
    shim = tmp_dir / "hil_shim.c"
    shim.write_text(
        '#include "hil_link.h"\nsize_t hil_link_size(void) { return sizeof(HilLink); }\n'
        "const HilCounters *hil_link_counters(const HilLink *l) { return &l->counters; }\n"
        "double hil_link_rtt(const HilLink *l) { return l->last_rtt; }\n"
    )
    lib = ctypes.CDLL(
        str(
            compile_shared(
                [SRC / "hil_sha256.c", SRC / "hil_protocol.c", SRC / "hil_link.c", shim], tmp_dir / "hil.so"
            )
        )
    )
    lib.hil_link_size.restype = ctypes.c_size_t
    lib.hil_crc32.restype = ctypes.c_uint32
    lib.hil_link_send.restype = ctypes.c_uint32
    lib.hil_reason_name.restype = ctypes.c_char_p
    lib.hil_link_counters.restype = ctypes.POINTER(HilCounters)
    lib.hil_link_rtt.restype = ctypes.c_double
    for name in ("hil_link_exchange", "hil_link_open"):
        getattr(lib, name).restype = ctypes.c_int
    lib.hil_link_exchange.argtypes = [
        ctypes.c_void_p,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_uint32,
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    lib.hil_link_open.argtypes = [
        ctypes.c_void_p,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_uint32,
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    lib.hil_link_send.argtypes = [
        ctypes.c_void_p,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_uint32,
    ]
    lib.hil_link_set_key.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.hil_hmac_sha256.argtypes = [
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_void_p,
    ]
    lib.hil_sha256.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.hil_pack_command_key.restype = lib.hil_pack_state_key.restype = ctypes.c_size_t
    lib.hil_pack_command_key.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.hil_pack_state_key.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.hil_parse_key.argtypes = [
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    lib.hil_load_key.argtypes = [
        ctypes.c_char_p,
        ctypes.c_void_p,
        ctypes.POINTER(ctypes.c_size_t),
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    return lib


def c_hmac(lib, key: bytes, data: bytes) -> bytes:
    out = (ctypes.c_ubyte * 32)()
    lib.hil_hmac_sha256(key, len(key), data, len(data), out)
    return bytes(out)


def c_load_key(lib, path) -> bytes:
    key, n, msg = (ctypes.c_ubyte * 4096)(), ctypes.c_size_t(), ctypes.create_string_buffer(512)
    if lib.hil_load_key(str(path).encode(), key, ctypes.byref(n), msg, 512):
        raise ValueError(msg.value.decode())
    return bytes(key[: n.value])


class LinkLost(RuntimeError):
    pass


class NativeLink:
    """hil_link.c with the API of hil_protocol.DeviceLink (exchange, counters, close)."""

    def __init__(
        self,
        lib,
        address="127.0.0.1",
        port=50210,
        local_port=0,
        receive_timeout=0.02,
        retry_interval=0.002,
        session=0,
        key: bytes | None = None,
    ):
        self.lib = lib
        self.buf = ctypes.create_string_buffer(lib.hil_link_size())
        msg = ctypes.create_string_buffer(512)
        if lib.hil_link_open(
            self.buf, address.encode(), port, local_port, receive_timeout, retry_interval, session, msg, 512
        ):
            raise OSError(msg.value.decode())
        if key is not None:  # version 2
            lib.hil_link_set_key(self.buf, key, len(key))

    def exchange(self, t, u1, u2, flags, refused_is_lost=True) -> HilState:
        state, msg = HilState(), ctypes.create_string_buffer(512)
        if self.lib.hil_link_exchange(
            self.buf, t, u1, u2, flags, int(refused_is_lost), ctypes.byref(state), msg, 512
        ):
            raise LinkLost(msg.value.decode())
        return state

    @property
    def counters(self) -> dict:
        c = self.lib.hil_link_counters(self.buf).contents
        return {"accepted": c.accepted, "retries": c.retries, **dict(zip(REASONS, c.rejected[:]))}

    def close(self):
        self.lib.hil_link_close(self.buf)
