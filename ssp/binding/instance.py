"""One FMU instance over our own ctypes binding of the FMI 2.0 and 3.0 co-simulation C API:
the calls the masters make, each returning the FMU's raw integer status (the callers turn a
status into an error), and for the C hot loop the instance's address (``handle``), its FMI
version and its functions' addresses (``pointers``).

    inst = load(folder, model_description, "hdu", logger)   # the binary loaded
    inst.instantiate(); inst.enter_initialization_mode(0.0); inst.exit_initialization_mode()
    inst.set_real(vr, values, n); inst.do_step(t, h); inst.get_real(vr, out, n)
    inst.terminate(); inst.free_instance(); inst.unload()

Value references are arrays of c_uint32 (:data:`ValueReference`); Real values float64 buffers
(a ctypes array or pointer, e.g. into numpy memory).  Integer values are Int32 (fmi2Integer,
fmi3Int32); Boolean values are an int in FMI 2 and a one-byte C bool in FMI 3 (``BOOLEAN``):
``set_integer`` / ``set_boolean`` / ``set_string`` take a ctypes array of the instance's type
or any sequence of Python values.
"""
from __future__ import annotations

import ctypes
import os
from ctypes import POINTER, c_bool, c_char_p, c_double, c_int, c_int32, c_size_t, c_uint32, c_void_p
from pathlib import Path
from typing import Callable

from .callbacks import Fmi2Callbacks, Fmi3Logger
from .library import BindingError, Library, binary_path
from .status import ERROR, OK, WARNING, status_name

ValueReference = c_uint32
Logger = Callable[[str, int, str, str], None]   # (instance name, status, category, message)
_P = c_void_p
_STATE_P = POINTER(c_void_p)

# the keys of Instance.pointers(), for the C hot loop
POINTER_KEYS = ("set_real", "get_real", "do_step", "get_state", "set_state", "free_state",
                "set_integer", "get_integer", "set_boolean", "get_boolean")

_VALUES = [_P, _P, c_size_t, _P]                 # (instance, vr[], nvr, values[])
_VALUES3 = [_P, _P, c_size_t, _P, c_size_t]      # (instance, vr[], nvr, values[], nValues)
_ONLY = [_P]
# key: (FMI 2.0 name, FMI 3.0 name, restype, FMI 2.0 argtypes, FMI 3.0 argtypes, required)
_FUNCTIONS = {
    "instantiate": ("fmi2Instantiate", "fmi3InstantiateCoSimulation", _P,
                    [c_char_p, c_int, c_char_p, c_char_p, _P, c_int, c_int],
                    [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool, c_bool, _P, c_size_t, _P, _P, _P], True),
    "free_instance": ("fmi2FreeInstance", "fmi3FreeInstance", None, _ONLY, _ONLY, True),
    "set_debug_logging": ("fmi2SetDebugLogging", "fmi3SetDebugLogging", c_int, [_P, c_int, c_size_t, _P],
                          [_P, c_bool, c_size_t, _P], False),
    "setup_experiment": ("fmi2SetupExperiment", None, c_int, [_P, c_int, c_double, c_double, c_int, c_double],
                         None, True),
    "enter_initialization_mode": ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode", c_int, _ONLY,
                                  [_P, c_bool, c_double, c_double, c_bool, c_double], True),
    "exit_initialization_mode": ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode", c_int, _ONLY, _ONLY,
                                 True),
    "terminate": ("fmi2Terminate", "fmi3Terminate", c_int, _ONLY, _ONLY, True),
    "reset": ("fmi2Reset", "fmi3Reset", c_int, _ONLY, _ONLY, False),
    "set_real": ("fmi2SetReal", "fmi3SetFloat64", c_int, _VALUES, _VALUES3, True),
    "get_real": ("fmi2GetReal", "fmi3GetFloat64", c_int, _VALUES, _VALUES3, True),
    "set_integer": ("fmi2SetInteger", "fmi3SetInt32", c_int, _VALUES, _VALUES3, False),
    "get_integer": ("fmi2GetInteger", "fmi3GetInt32", c_int, _VALUES, _VALUES3, False),
    "set_boolean": ("fmi2SetBoolean", "fmi3SetBoolean", c_int, _VALUES, _VALUES3, False),
    "get_boolean": ("fmi2GetBoolean", "fmi3GetBoolean", c_int, _VALUES, _VALUES3, False),
    "set_string": ("fmi2SetString", "fmi3SetString", c_int, _VALUES, _VALUES3, False),
    "do_step": ("fmi2DoStep", "fmi3DoStep", c_int, [_P, c_double, c_double, c_int],
                [_P, c_double, c_double, c_bool, _P, _P, _P, _P], True),
    "get_state": ("fmi2GetFMUstate", "fmi3GetFMUState", c_int, [_P, _STATE_P], [_P, _STATE_P], False),
    "set_state": ("fmi2SetFMUstate", "fmi3SetFMUState", c_int, [_P, _P], [_P, _P], False),
    "free_state": ("fmi2FreeFMUstate", "fmi3FreeFMUState", c_int, [_P, _STATE_P], [_P, _STATE_P], False),
    "serialized_state_size": ("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize", c_int,
                              [_P, _P, POINTER(c_size_t)], [_P, _P, POINTER(c_size_t)], False),
    "serialize_state": ("fmi2SerializeFMUstate", "fmi3SerializeFMUState", c_int, [_P, _P, _P, c_size_t],
                        [_P, _P, _P, c_size_t], False),
    "deserialize_state": ("fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState", c_int,
                          [_P, _P, c_size_t, _STATE_P], [_P, _P, c_size_t, _STATE_P], False),
}
_CO_SIMULATION = 1   # fmi2Type fmi2CoSimulation


def function_name(key: str, version: int) -> str:
    """The FMI name of our call ``key`` in FMI ``version`` ("get_real" -> "fmi2GetReal" /
    "fmi3GetFloat64"; "enter_initialization_mode" -> "fmi2EnterInitializationMode")."""
    n2, n3 = _FUNCTIONS[key][:2]
    return (n2 if version == 2 else n3) or n2


class Instance:
    """One instance of an FMU's binary (FMI ``version`` 2 or 3), loaded by :func:`load`.

    ``functions``: our key ("set_real", "do_step", ...) -> the ctypes function; the calls below
    look each up there at call time and :meth:`pointers` reads its addresses from it, so a test
    may replace one (with a ctypes callback of the same signature) for the Python and the C
    loop alike."""

    BOOLEAN: type = c_int
    INTEGER: type = c_int32

    def __init__(self, library: Library, version: int, token: str, name: str, resources: Path,
                 logger: Logger | None = None):
        self.library, self.version, self.name = library, version, name
        self.token, self.resources = token, Path(resources).resolve()
        self.logger = logger
        self.handle = 0                      # the fmi2Component / fmi3Instance, 0 before instantiate
        self.functions: dict[str, object] = {}
        for key, (n2, n3, restype, a2, a3, required) in _FUNCTIONS.items():
            fname = n2 if version == 2 else n3
            if fname is not None:
                f = library.function(fname, restype, a2 if version == 2 else a3, required)
                if f is not None:
                    self.functions[key] = f
        self._callbacks = None               # kept alive while the FMU may call them

    # ------------------------------------------------------------------ naming
    def function_name(self, key: str) -> str:
        """The FMI name of the call ``key`` ("do_step" -> "fmi2DoStep" / "fmi3DoStep")."""
        return function_name(key, self.version)

    def status_name(self, status: int) -> str:
        return status_name(status, self.version)

    def _fn(self, key: str):
        f = self.functions.get(key)
        if f is None:
            raise BindingError(f"{self.library.path.name} does not export {self.function_name(key)}")
        return f

    def _log(self, instance_name: str, status: int, category: str, message: str) -> None:
        if self.logger is not None:
            self.logger(instance_name or self.name, status, category, message)

    # ------------------------------------------------------------------ C hot loop
    def pointers(self) -> dict[str, int]:
        """The addresses of the FMI functions the C loop calls (0: not exported)."""
        return {k: (ctypes.cast(self.functions[k], c_void_p).value or 0) if k in self.functions else 0
                for k in POINTER_KEYS}

    # ------------------------------------------------------------------ life cycle
    def set_debug_logging(self, categories, on: bool = True) -> int:
        cats = [c.encode("utf-8") for c in categories]
        return self._fn("set_debug_logging")(self.handle, int(on) if self.version == 2 else bool(on), len(cats),
                                             (c_char_p * max(len(cats), 1))(*cats))

    def exit_initialization_mode(self) -> int:
        return self._fn("exit_initialization_mode")(self.handle)

    def terminate(self) -> int:
        return self._fn("terminate")(self.handle)

    def reset(self) -> int:
        return self._fn("reset")(self.handle)

    def free_instance(self) -> int:
        """fmi2FreeInstance / fmi3FreeInstance (OK; nothing when not instantiated)."""
        if self.handle:
            self._fn("free_instance")(self.handle)
            self.handle = 0
        return OK

    def unload(self) -> None:
        """Unload the binary (after free_instance); the instance is unusable after."""
        self.functions = {}
        self.library.unload()
        self._callbacks = None

    # ------------------------------------------------------------------ values
    def set_real(self, vr, values, n: int | None = None) -> int:
        return self._values("set_real", vr, values, n)

    def get_real(self, vr, out, n: int | None = None) -> int:
        return self._values("get_real", vr, out, n)

    def set_integer(self, vr, values, n: int | None = None) -> int:
        return self._values("set_integer", vr, self._array(self.INTEGER, values), n)

    def get_integer(self, vr, out, n: int | None = None) -> int:
        return self._values("get_integer", vr, out, n)

    def set_boolean(self, vr, values, n: int | None = None) -> int:
        return self._values("set_boolean", vr, self._array(self.BOOLEAN, values), n)

    def get_boolean(self, vr, out, n: int | None = None) -> int:
        return self._values("get_boolean", vr, out, n)

    def set_string(self, vr, values, n: int | None = None) -> int:
        arr = values if isinstance(values, ctypes.Array) else \
            (c_char_p * max(len(values), 1))(*[str(v).encode("utf-8") for v in values])
        return self._values("set_string", vr, arr, n)

    @staticmethod
    def _array(ctype, values):
        if isinstance(values, ctypes.Array):
            return values
        values = list(values)
        return (ctype * max(len(values), 1))(*[ctype(v).value for v in values])

    def _values(self, key: str, vr, values, n: int | None) -> int:
        raise NotImplementedError

    # ------------------------------------------------------------------ FMU state
    def get_state(self, state: c_void_p) -> int:
        """The FMU state into ``state`` (a c_void_p: NULL for a new one, else overwritten)."""
        return self._fn("get_state")(self.handle, ctypes.byref(state))

    def set_state(self, state: c_void_p) -> int:
        return self._fn("set_state")(self.handle, state)

    def free_state(self, state: c_void_p) -> int:
        """Free ``state`` (NULL after, when the FMU freed it)."""
        st = self._fn("free_state")(self.handle, ctypes.byref(state))
        if st <= WARNING:
            state.value = None   # (not every FMU sets it to NULL)
        return st

    def serialize_state(self, state: c_void_p) -> tuple[int, bytes]:
        """(status, the serialized ``state``; b"" when a call failed)."""
        size = c_size_t()
        st = self._fn("serialized_state_size")(self.handle, state, ctypes.byref(size))
        if st > WARNING:
            return st, b""
        buf = ctypes.create_string_buffer(size.value)
        st2 = self._fn("serialize_state")(self.handle, state, buf, size.value)
        return max(st, st2), (buf.raw if st2 <= WARNING else b"")

    def deserialize_state(self, data: bytes, state: c_void_p) -> int:
        """The state serialized in ``data`` into ``state`` (NULL for a new one)."""
        buf = ctypes.create_string_buffer(bytes(data), len(data))
        return self._fn("deserialize_state")(self.handle, buf, len(data), ctypes.byref(state))


class Fmi2Instance(Instance):
    BOOLEAN = c_int

    def instantiate(self, visible: bool = False, logging_on: bool = False) -> int:
        """fmi2Instantiate as co-simulation; OK, or fmi2Error when it returned NULL."""
        if self._callbacks is None:   # (once: an instance freed and instantiated again keeps them)
            self._callbacks = Fmi2Callbacks(self._log)
            self._location = self.resources.as_uri().encode("utf-8")
        self._name_b, self._token_b = self.name.encode("utf-8"), self.token.encode("utf-8")
        self.handle = self._fn("instantiate")(self._name_b, _CO_SIMULATION, self._token_b, self._location,
                                              self._callbacks.pointer(), int(visible), int(logging_on)) or 0
        return OK if self.handle else ERROR

    def enter_initialization_mode(self, start_time: float, stop_time: float | None = None,
                                  tolerance: float | None = None) -> int:
        """fmi2SetupExperiment, then (unless it failed) fmi2EnterInitializationMode."""
        st = self._fn("setup_experiment")(self.handle, int(tolerance is not None), tolerance or 0.0,
                                          float(start_time), int(stop_time is not None), stop_time or 0.0)
        if st > WARNING:
            return st
        return max(st, self._fn("enter_initialization_mode")(self.handle))

    def _values(self, key: str, vr, values, n: int | None) -> int:
        return self._fn(key)(self.handle, vr, len(vr) if n is None else n, values)

    # the Python loop's calls, direct
    def set_real(self, vr, values, n: int | None = None) -> int:
        return self.functions["set_real"](self.handle, vr, len(vr) if n is None else n, values)

    def get_real(self, vr, out, n: int | None = None) -> int:
        return self.functions["get_real"](self.handle, vr, len(vr) if n is None else n, out)

    def do_step(self, t: float, h: float, no_set_prior: bool = True) -> int:
        return self.functions["do_step"](self.handle, t, h, int(no_set_prior))


class Fmi3Instance(Instance):
    BOOLEAN = c_bool

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        # fmi3DoStep's out-arguments of the last step
        self._event, self._terminate, self._early = c_bool(), c_bool(), c_bool()
        self._last_time = c_double()
        self._step_out = tuple(ctypes.byref(x) for x in (self._event, self._terminate, self._early,
                                                         self._last_time))

    @property
    def event_handling_needed(self) -> bool:
        return self._event.value

    @property
    def terminate_simulation(self) -> bool:
        return self._terminate.value

    @property
    def early_return(self) -> bool:
        return self._early.value

    @property
    def last_successful_time(self) -> float:
        return self._last_time.value

    def instantiate(self, visible: bool = False, logging_on: bool = False) -> int:
        """fmi3InstantiateCoSimulation (no event mode, no early return); OK, or fmi3Error when it
        returned NULL."""
        if self._callbacks is None:
            self._callbacks = Fmi3Logger(self.name, self._log)
            self._location = (str(self.resources) + os.sep).encode("utf-8")
        self._name_b, self._token_b = self.name.encode("utf-8"), self.token.encode("utf-8")
        self.handle = self._fn("instantiate")(self._name_b, self._token_b, self._location, visible, logging_on,
                                              False, False, None, 0, None, self._callbacks.callback, None) or 0
        return OK if self.handle else ERROR

    def enter_initialization_mode(self, start_time: float, stop_time: float | None = None,
                                  tolerance: float | None = None) -> int:
        return self._fn("enter_initialization_mode")(self.handle, tolerance is not None, tolerance or 0.0,
                                                     float(start_time), stop_time is not None, stop_time or 0.0)

    def _values(self, key: str, vr, values, n: int | None) -> int:
        n = len(vr) if n is None else n
        return self._fn(key)(self.handle, vr, n, values, n)

    def do_step(self, t: float, h: float, no_set_prior: bool = True) -> int:
        """fmi3DoStep; its out-arguments: event_handling_needed, terminate_simulation,
        early_return, last_successful_time."""
        return self.functions["do_step"](self.handle, t, h, no_set_prior, *self._step_out)


def load(folder: Path, model_description, name: str, logger: Logger | None = None) -> Instance:
    """Load the binary of the extracted FMU ``folder`` (its fmpy model description: fmiVersion,
    guid / instantiationToken, coSimulation.modelIdentifier) for one instance named ``name``;
    ``logger(instance name, status, category, message)`` gets the FMU's log messages.
    BindingError when the FMU is no FMI 2.0 / 3.0 co-simulation FMU, or its binary cannot be
    loaded."""
    md = model_description
    version = {"2.0": 2}.get(md.fmiVersion, 3 if str(md.fmiVersion).startswith("3.") else None)
    if version is None:
        raise BindingError(f"FMI version {md.fmiVersion} is not supported (2.0 and 3.0 are)")
    if md.coSimulation is None:
        raise BindingError("the FMU does not support co-simulation")
    model = md.coSimulation.modelIdentifier
    lib = Library(binary_path(folder, model, version))
    token = md.guid if version == 2 else md.instantiationToken
    cls = Fmi2Instance if version == 2 else Fmi3Instance
    try:
        return cls(lib, version, token, name, Path(folder) / "resources", logger)
    except BindingError:
        lib.unload()
        raise
