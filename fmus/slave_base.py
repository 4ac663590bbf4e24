"""The shared base slave of every hydroleg FMU: all FMI/ctypes plumbing, once.

Part of each FMU's slave module, which fmus/build.py generates (slave_module,
content-hashed name): this text, then the component's class::

    class VariableLoadHDU(CoreSlave):
        description = "<the table's description>"

so FMUs built from different versions of hydroleg never share a stale copy in
one interpreter.  Depends on the standard library and pythonfmu only.

The variables, their value references and their ranges come from the
component's table (``<Model>.json`` next to this file, generated from the
TOML); the equations live in ``<Model>_core.so``.

Error policy: nothing raises into pythonfmu (an exception there becomes
fmi2Fatal and destroys the instance).  A bad parameter or input is logged
with status fmi2Error naming the variable and its valid range; the FMI shim
wrapped around pythonfmu's library (fmus/shim/fmi2_shim.c) turns that into
the fmi2Error return code of the call.

Ownership: the slave's CCore owns the C core and its buffers.  The shim's C
fast path borrows them on a lease (ShimLink, CCore.lease) that CCore.free,
the one place a core is freed, revokes before it frees: the shim never
steps a core that is gone (docs/architecture.md, "Ownership and teardown").
"""
from __future__ import annotations

import ctypes
import json
import os
import base64
from typing import Any

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave as _PyFmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

_c_double_p = ctypes.POINTER(ctypes.c_double)
HL_WARN = 4   # hl_core.h: the step was taken, hl_last_error holds a plausibility warning


class CoreError(RuntimeError):
    """The C core refused a parameter, an input or diverged."""


class CCore:
    """ctypes binding of one component core (the API of components/common/hl_core.h)."""

    def __init__(self, lib_path: str):
        # PyDLL keeps the GIL during core calls: engines such as libcosim step FMUs from
        # several threads, and pythonfmu assumes the GIL is held while its slave runs
        self.path = os.path.abspath(lib_path)
        self.lib = lib = ctypes.PyDLL(self.path)
        lib.hl_num_params.restype = ctypes.c_int
        lib.hl_num_inputs.restype = ctypes.c_int
        lib.hl_num_outputs.restype = ctypes.c_int
        lib.hl_check_param.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
        lib.hl_check_param.restype = ctypes.c_int
        lib.hl_create.argtypes = [_c_double_p, ctypes.c_char_p, ctypes.c_size_t]
        lib.hl_create.restype = ctypes.c_void_p
        lib.hl_free.argtypes = [ctypes.c_void_p]
        lib.hl_free.restype = None
        lib.hl_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, _c_double_p, _c_double_p]
        lib.hl_step.restype = ctypes.c_int
        lib.hl_outputs.argtypes = [ctypes.c_void_p, _c_double_p, _c_double_p]
        lib.hl_outputs.restype = ctypes.c_int
        lib.hl_last_error.argtypes = [ctypes.c_void_p]
        lib.hl_last_error.restype = ctypes.c_char_p
        lib.hl_step_series.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int,
                                       _c_double_p, _c_double_p]
        lib.hl_step_series.restype = ctypes.c_int
        lib.hl_state_size.restype = ctypes.c_size_t
        lib.hl_get_state.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.hl_get_state.restype = None
        lib.hl_set_state.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.hl_check_state.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
        lib.hl_check_state.restype = ctypes.c_int
        lib.hl_set_state.restype = None
        self.np, self.nu, self.ny = lib.hl_num_params(), lib.hl_num_inputs(), lib.hl_num_outputs()
        self.p = (ctypes.c_double * max(self.np, 1))()
        self.u = (ctypes.c_double * max(self.nu, 1))()
        self.y = (ctypes.c_double * max(self.ny, 1))()
        self._p_ptr = ctypes.cast(self.p, _c_double_p)
        self._u_ptr = ctypes.cast(self.u, _c_double_p)
        self._y_ptr = ctypes.cast(self.y, _c_double_p)
        self._err = ctypes.create_string_buffer(320)
        self.handle = None
        self._lessee = None     # the ShimLink that borrows handle and the buffers (fast path)
        self._state_size = lib.hl_state_size()
        self._step = lib.hl_step

    def check_param(self, index: int, value: float) -> str | None:
        if self.lib.hl_check_param(index, value, self._err, len(self._err)):
            return self._err.value.decode()
        return None

    def create(self, check: bool = True) -> str | None:
        """A new core and its first outputs; with check an error of those outputs (a start
        computed from the inputs that cannot be reached) is the message (hl_fmi.c create_core)."""
        self.free()
        h = self.lib.hl_create(self._p_ptr, self._err, len(self._err))
        if not h:
            return self._err.value.decode()
        self.handle = h
        rc = self.lib.hl_outputs(h, self._u_ptr, self._y_ptr)
        if check and rc not in (0, HL_WARN):
            msg = self.last_error()
            self.free()
            return msg
        return None

    def step(self, t: float, h: float) -> int:
        return self._step(self.handle, t, h, self._u_ptr, self._y_ptr)

    def step_series(self, t0: float, h: float, inputs) -> int:
        """n steps in one call; inputs: C-contiguous float64 array of shape (n, nu)."""
        n = len(inputs)
        ptr = inputs.ctypes.data_as(_c_double_p) if inputs.size else self._u_ptr
        return self.lib.hl_step_series(self.handle, t0, h, n, ptr, self._y_ptr)

    def last_error(self) -> str:
        return self.lib.hl_last_error(self.handle).decode()

    def get_state(self) -> bytes:
        buf = ctypes.create_string_buffer(self._state_size)
        self.lib.hl_get_state(self.handle, buf)
        return buf.raw

    def set_state(self, raw: bytes) -> None:
        """Restore a state of hl_get_state's bytes, after the core's own check of its invariants
        (hl_check_state, as the native FMI layer makes it): CoreError naming what is wrong."""
        if len(raw) != self._state_size:
            raise CoreError(f"state of {len(raw)} bytes, core expects {self._state_size}")
        msg = self.check_state(raw)
        if msg:
            raise CoreError(msg)
        self.lib.hl_set_state(self.handle, ctypes.create_string_buffer(raw, self._state_size))

    def check_state(self, raw: bytes) -> str | None:
        """Why this core cannot run the state ``raw`` (hl_check_state), or None."""
        if len(raw) != self._state_size:
            return f"state of {len(raw)} bytes, core expects {self._state_size}"
        buf = ctypes.create_string_buffer(raw, self._state_size)
        if self.lib.hl_check_state(self.handle, buf, self._err, len(self._err)):
            return f"state refused: {self._err.value.decode()}"
        return None

    def lease(self, link: "ShimLink", model: str, vr_buf, vr_index) -> bool:
        """Lend the core and its buffers to the shim's fast path until the next free()."""
        self.revoke()
        if not self.handle or not link.attach(self, model, vr_buf, vr_index):
            return False
        self._lessee = link
        return True

    def revoke(self) -> None:
        if self._lessee is not None:
            self._lessee.detach(self.handle)
            self._lessee = None

    def free(self) -> None:
        """The only place a core is freed: the lease goes first."""
        self.revoke()
        if self.handle:
            self.lib.hl_free(self.handle)
            self.handle = None

    def __del__(self):
        try:
            self.free()
        except Exception:
            pass


class ShimLink:
    """The lease functions of this FMU's shim (fmus/shim/fmi2_shim.c), or none.

    The shim is the FMU's binary, binaries/linux64/<Model>.so beside
    resources/, already loaded by the importer (RTLD_NOLOAD: never a second
    copy).  Its calls reach the instance whose FMI call is running on this
    thread, so the slave keeps no pointer to the shim."""

    def __init__(self, lib):
        self._attach, self._detach = lib.hydroleg_shim_attach, lib.hydroleg_shim_detach
        self._attach.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p, _c_double_p, _c_double_p,
                                 _c_double_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.POINTER(ctypes.c_uint32)]
        self._attach.restype = ctypes.c_int
        self._detach.argtypes = [ctypes.c_void_p]
        self._detach.restype = None

    @classmethod
    def find(cls, resources: str, model: str) -> "ShimLink | None":
        if os.environ.get("HYDROLEG_NO_FASTPATH") == "1" or not resources:
            return None
        path = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", "linux64", f"{model}.so")
        try:
            return cls(ctypes.PyDLL(path, mode=os.RTLD_NOW | getattr(os, "RTLD_NOLOAD", 0)))
        except (OSError, AttributeError):   # not loaded from there, not Linux, or an older shim
            return None

    def attach(self, core: CCore, model: str, vr_buf, vr_index) -> bool:
        return bool(self._attach(core.path.encode(), model.encode(), core.handle, core._p_ptr, core._u_ptr,
                                 core._y_ptr, len(vr_index), vr_buf, vr_index))

    def detach(self, handle) -> None:
        self._detach(handle)


_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"parameters": Fmi2Causality.parameter, "inputs": Fmi2Causality.input,
              "outputs": Fmi2Causality.output, "calculated": Fmi2Causality.calculatedParameter}
_VARIABILITY = {"parameters": Fmi2Variability.fixed, "inputs": Fmi2Variability.continuous,
                "outputs": Fmi2Variability.continuous, "calculated": Fmi2Variability.fixed}


class CoreSlave(_PyFmi2Slave):
    """Base of every hydroleg slave. Subclasses set only ``description``."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        model = type(self).__name__
        self.modelName = model
        here = self.resources or os.path.dirname(os.path.abspath(__file__))
        with open(os.path.join(here, f"{model}.json")) as f:
            spec = json.load(f)
        self.core = CCore(os.path.join(here, spec["core"]))
        self._spec = spec["variables"]
        self._failed = False
        self._initialized = False
        # vr -> (array, index, name, type); arrays are the core's ctypes buffers
        self._loc: list[tuple[Any, int, str, str]] = []
        arrays = {"parameters": self.core.p, "inputs": self.core.u,
                  "outputs": self.core.y, "calculated": self.core.y}
        for v in self._spec:
            arr = arrays[v["section"]]
            if v["section"] in ("parameters", "inputs"):
                arr[v["index"]] = v["start"]
            cls = _TYPES[v["type"]]
            kw = dict(causality=_CAUSALITY[v["section"]], description=v["description"],
                      variability=_VARIABILITY[v["section"]])
            if v["section"] == "calculated":
                kw["initial"] = Fmi2Initial.calculated
            conv = bool if v["type"] == "Boolean" else (int if v["type"] == "Integer" else float)
            settable = v["section"] in ("parameters", "inputs")
            var = cls(v["name"], getter=self._getter(arr, v["index"], conv),
                      setter=self._setter(arr, v["index"]) if settable else None, **kw)
            self.register_variable(var, nested=False)
            if not settable:
                var.setter = None
            self._loc.append((arr, v["index"], v["name"], v["section"]))
        self._u = self.core.u
        self._in_vr = {vr: idx for vr, (a, idx, n, s) in enumerate(self._loc) if s == "inputs"}
        self._link = ShimLink.find(self.resources, model)
        self._vr_map = self._fast_map()

    def _fast_map(self):
        """Per value reference the buffer ('p', 'u', 'y'; 0: not a Real) and index, for the shim."""
        code = {"parameters": b"p", "inputs": b"u", "outputs": b"y", "calculated": b"y"}
        bufs = b"".join(code[section] if v["type"] == "Real" else b"\0"
                        for (arr, i, name, section), v in zip(self._loc, self._spec))
        index = (ctypes.c_uint32 * max(len(self._loc), 1))(*[i for (arr, i, name, section) in self._loc])
        return ctypes.create_string_buffer(bufs, max(len(bufs), 1)), index

    # -- variable access -------------------------------------------------
    @staticmethod
    def _getter(arr, i, conv):
        return lambda: conv(arr[i])

    @staticmethod
    def _setter(arr, i):
        def set_(v):
            arr[i] = float(v)
        return set_

    def _error(self, msg: str) -> None:
        self._failed = True
        self.log(msg.replace("%", "%%"), Fmi2Status.error)

    def get_real(self, vrs):
        if not self._initialized:
            self._initial_outputs()
        loc = self._loc
        return [loc[vr][0][loc[vr][1]] for vr in vrs]

    def _initial_outputs(self):
        """Outputs in initialization mode (FMI 2.0: they must be computable there).

        Engines such as OSP libcosim exchange outputs to inputs before
        fmi2ExitInitializationMode; without this they would read the start
        values (zeros) instead of the outputs at t0.  The core is created
        provisionally from the current parameters and inputs (again only when
        those changed); fmi2ExitInitializationMode creates it afresh.  An
        inconsistent parameter set is reported there, not here."""
        if self._failed:
            return
        key = (bytes(self.core.p), bytes(self.core.u))
        if key == getattr(self, "_init_key", None):
            return
        self._init_key = key
        self.core.create(check=False)

    def set_real(self, vrs, values):
        u, in_vr = self._u, self._in_vr
        for vr, value in zip(vrs, values):
            i = in_vr.get(vr)
            if i is not None:
                u[i] = value
            else:
                self._set_other(vr, value)

    def set_integer(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._set_other(vr, float(value))

    def set_boolean(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._set_other(vr, 1.0 if value else 0.0)

    def _set_other(self, vr, value):
        if not 0 <= vr < len(self._loc):
            self._error(f"{self.modelName}: no variable with value reference {vr}")
            return
        arr, i, name, section = self._loc[vr]
        if section == "parameters":
            if self._initialized:
                self._error(f"{self.modelName}: parameter {name} is fixed after initialisation")
                return
            msg = self.core.check_param(i, value)
            if msg:
                self._error(f"{self.modelName}: {msg}")
                return
            arr[i] = value
        elif section == "inputs":
            arr[i] = value
        else:
            self._error(f"{self.modelName}: variable {name} is an output and cannot be set")

    # -- life cycle --------------------------------------------------------
    def exit_initialization_mode(self):
        if self._failed:
            return
        msg = self.core.create()
        if msg:
            self._error(f"{self.modelName}: {msg}")
            return
        self._initialized = True
        self._lend_core()

    def _lend_core(self):
        """Lend the core to the shim's C fast path (fmus/shim/fmi2_shim.c).

        The shim then serves fmi2SetReal (inputs), fmi2GetReal and fmi2DoStep in
        C on the same memory; everything else stays here.  Granted after every
        (re)creation of the core while initialised; CCore.free revokes it.
        HYDROLEG_NO_FASTPATH=1 disables it."""
        if self._link is not None and self._initialized and not self._failed:
            self.core.lease(self._link, self.modelName, *self._vr_map)

    def do_step(self, current_time, step_size):
        if self._failed or not self._initialized:
            if not self._failed:
                self._error(f"{self.modelName}: doStep before initialisation")
            return False
        rc = self.core.step(current_time, step_size)
        if rc == HL_WARN:   # step done; the core's plausibility warning (hl_core.h)
            self.log(f"{self.modelName}: {self.core.last_error()}".replace("%", "%%"), Fmi2Status.warning)
            return True
        if rc:
            self._error(f"{self.modelName}: {self.core.last_error()}")
            return False
        return True

    def terminate(self):
        self.core.free()
        self._initialized = False

    # -- FMU state: the core's full state plus the inputs and parameters ---
    def _get_fmu_state(self):
        core_state = self.core.get_state() if self.core.handle else b""
        return {"p": bytes(self.core.p), "u": bytes(self.core.u), "y": bytes(self.core.y),
                "core": core_state, "init": self._initialized, "failed": self._failed}

    def _set_fmu_state(self, state):
        c = self.core
        fresh = self._initialized and not state["init"]
        refused = state["core"] and not fresh and c.handle and c.check_state(state["core"])
        if refused:   # checked before anything is written: a refused state changes nothing (fmi2Error)
            self.log(f"{self.modelName}: {refused}".replace("%", "%%"), Fmi2Status.error)
            return
        ctypes.memmove(c.p, state["p"], len(state["p"]))
        ctypes.memmove(c.u, state["u"], len(state["u"]))
        ctypes.memmove(c.y, state["y"], len(state["y"]))
        # SetFMUstate keeps the FMI mode: a state of initialization mode restored while
        # initialised starts the core afresh from the restored parameters, as
        # ExitInitializationMode makes it (a fresh run from that state)
        if fresh or (state["core"] and not c.handle):
            msg = c.create(check=fresh)
            if msg:
                self._error(f"{self.modelName}: {msg}")
                return
        if state["core"] and not fresh:
            try:
                c.set_state(state["core"])   # a core made just now from the restored parameters
            except CoreError as e:
                self._error(f"{self.modelName}: {e}")
                return
        self._initialized, self._failed = self._initialized or state["init"], state["failed"]
        self._lend_core()

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        enc = {k: base64.b64encode(v).decode() if isinstance(v, bytes) else v for k, v in state.items()}
        return json.dumps(enc).encode()

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        raw = json.loads(data.decode())
        if not isinstance(raw, dict) or set(raw) != {"p", "u", "y", "core", "init", "failed"}:
            raise ValueError("not a hydroleg FMU state")
        return {k: base64.b64decode(v) if k in ("p", "u", "y", "core") else bool(v) for k, v in raw.items()}

