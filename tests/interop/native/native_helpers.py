"""Helpers of the native FMU tests: scenarios, the C host, fmpy runs of both FMU kinds.

A scenario is one component run: every parameter at its table default (plus a
few overrides that make a signal move), sine inputs around their start values,
N steps of size H.  The same scenario runs in the pythonfmu FMU through fmpy,
in the native FMI 2 FMU through the C host (tests/native/host.c) on each
platform, and in the native FMI 3 FMU through fmpy.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from hydroleg.fmus import build, native, table as tbl

HERE = Path(__file__).resolve().parent
H = 2.5e-4
N = 200
MODELS = [next(d.glob("*.toml")).stem for d in build.component_dirs()]
# parameter overrides so that every component's outputs move in the scenario
OVERRIDES = {"SignalSource": {"step_height": 1.0, "step_time": 0.005, "sine_amplitude": 0.5, "sine_freq": 50.0}}
AMPLITUDE = {"V": 0.5, "N": 200.0, "m": 2e-3, "m/s": 0.02, "m3/s": 2e-6, "Pa": 2e5, "rad": 0.1,
             "rad/s": 0.5, "1": 0.3}
WINE_PREFIX = build.BUILD / "wine-prefix"


def fmpy_include() -> Path:
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def component_dir(model: str) -> Path:
    return next(d for d in build.component_dirs() if (d / f"{model}.toml").exists())


def table(model: str) -> tbl.Table:
    return tbl.load(component_dir(model) / f"{model}.toml")


# ------------------------------------------------------------------ platforms
@dataclass(frozen=True)
class Runner:
    platform: str                # fmus.native platform name
    compiler: str | None         # host compiler (None: missing)
    command: tuple[str, ...]     # prefix that runs a host binary (() = directly)
    missing: str                 # why it cannot run here ("" = it can)


def runner(platform: str) -> Runner:
    plat = native.platform(platform)
    cc = plat.cc()
    if plat.name == "x86_64-linux":
        return Runner(plat.name, cc, (), "" if cc else "no C compiler")
    if plat.name == "x86_64-windows":
        wine = shutil.which("wine64") or shutil.which("wine")
        why = "" if cc and wine else f"needs x86_64-w64-mingw32-gcc and wine64 (found: {cc}, {wine})"
        return Runner(plat.name, cc, (wine,) if wine else (), why)
    qemu = shutil.which("qemu-aarch64")
    libc = Path("/usr/aarch64-linux-gnu/lib/ld-linux-aarch64.so.1").exists()
    why = "" if cc and qemu and libc else \
        f"needs aarch64-linux-gnu-gcc, libc6-dev-arm64-cross and qemu-user (found: {cc}, {qemu}, libc {libc})"
    return Runner(plat.name, cc, (qemu, "-L", "/usr/aarch64-linux-gnu") if qemu else (), why)


def runnable_platforms() -> list[str]:
    """The platforms whose binaries these tests can build and run: the ones shipped."""
    return [p for p in native.PLATFORMS if not runner(p).missing]


def ensure_native_fmus() -> list[str]:
    """Build build/native/fmi{2,3}/*.fmu for the runnable platforms unless they are current."""
    plats = runnable_platforms()
    stale = [(d, v) for d in build.component_dirs() for v in (2, 3)
             if not native.is_current(d, v, plats)]
    if stale:
        native.build_all(plats)
    return plats


def native_fmu(model: str, version: int) -> Path:
    return native.NATIVE_DIR / f"fmi{version}" / f"{model}.fmu"


def unpack(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def token_of(fmu: Path) -> str:
    md = read_model_description(str(fmu))
    return md.guid or md.instantiationToken


# ------------------------------------------------------------------ scenarios
@dataclass
class Scenario:
    model: str
    params: list[tuple[str, int, float]]      # (type letter, vr, value) for every parameter
    in_vrs: list[int]
    out_vrs: list[int]
    times: np.ndarray                         # N communication points t_k
    inputs: np.ndarray                        # N x nin, held over step k
    h: float = H


def scenario(model: str, n: int = N, h: float = H) -> Scenario:
    t = table(model)
    vr = {v.name: i for i, v in enumerate(t.variables)}
    over = OVERRIDES.get(model, {})
    params = [(v.type[0], vr[v.name], float(over.get(v.name, v.start))) for v in t.parameters]
    times = np.array([k * h for k in range(n)])
    cols = []
    for i, v in enumerate(t.inputs):
        base = v.start if v.start else (3e6 if v.unit == "Pa" else 0.0)
        amp = AMPLITUDE.get(v.unit, 0.1)
        cols.append(base + amp * np.sin(2 * math.pi * 40.0 * times + i))
    inputs = np.column_stack(cols) if cols else np.zeros((n, 0))
    outs = [vr[v.name] for v in t.outputs]
    return Scenario(model, params, [vr[v.name] for v in t.inputs], outs, times, inputs, h)


def write_scenario(s: Scenario, folder: Path) -> tuple[Path, Path]:
    """params and scenario files of the host (values as repr: exact round trip)."""
    folder.mkdir(parents=True, exist_ok=True)
    pf, sf = folder / f"{s.model}.params", folder / f"{s.model}.scenario"
    pf.write_text("".join(f"{k} {vr} {value!r}\n" for k, vr, value in s.params))
    lines = [f"{len(s.times)} {len(s.in_vrs)} {len(s.out_vrs)}", " ".join(map(str, s.in_vrs)),
             " ".join(map(str, s.out_vrs))]
    lines += [" ".join(repr(float(x)) for x in (t, s.h, *row)) for t, row in zip(s.times, s.inputs)]
    sf.write_text("\n".join(lines) + "\n")
    return pf, sf


def read_outputs(path: Path) -> np.ndarray:
    return np.array([[float(x) for x in line.split()] for line in path.read_text().splitlines()])


# ------------------------------------------------------------------ fmpy runs
def fmi2_instantiate(fmu, log: list | None = None) -> None:
    """fmu.instantiate with our own logger callback (kept alive on the fmu object).

    fmpy's default FMI 2 logger goes through one process-wide C proxy that keeps
    the last Python logger registered; after an in-process ssp.master run has
    dropped its logger, a default-logger FMU that logs crashes the process (seen
    with the pythonfmu FMUs as well)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)
    sink = [] if log is None else log

    def logger(env, name, status, category, message):
        sink.append((status, message.decode(errors="replace")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu._hl_callbacks, fmu._hl_log = cb, sink
    fmu.instantiate(callbacks=cb)


def _apply_params(fmu, s: Scenario, setter_real, setter_bool) -> None:
    for kind, vr, value in s.params:
        if kind == "B":
            setter_bool([vr], [value != 0.0])
        else:
            setter_real([vr], [value])


def run_fmi2_in_fmpy(path: Path, s: Scenario) -> np.ndarray:
    """The scenario in an FMI 2.0 FMU (pythonfmu's or a native one) through fmpy's FMU2Slave."""
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=s.model)
    try:
        fmi2_instantiate(fmu)
        fmu.setupExperiment(startTime=float(s.times[0]))
        fmu.enterInitializationMode()
        _apply_params(fmu, s, fmu.setReal, fmu.setBoolean)
        rows = []
        if s.in_vrs:
            fmu.setReal(s.in_vrs, list(s.inputs[0]))
        fmu.exitInitializationMode()
        rows.append(fmu.getReal(s.out_vrs))
        for t, u in zip(s.times, s.inputs):
            if s.in_vrs:
                fmu.setReal(s.in_vrs, list(u))
            fmu.doStep(currentCommunicationPoint=float(t), communicationStepSize=s.h)
            rows.append(fmu.getReal(s.out_vrs))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


def run_fmi3_in_fmpy(path: Path, s: Scenario) -> np.ndarray:
    from fmpy.fmi3 import FMU3Slave
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=s.model)
    try:
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=float(s.times[0]))
        _apply_params(fmu, s, fmu.setFloat64, fmu.setBoolean)
        if s.in_vrs:
            fmu.setFloat64(s.in_vrs, list(s.inputs[0]))
        fmu.exitInitializationMode()
        rows = [fmu.getFloat64(s.out_vrs)]
        for t, u in zip(s.times, s.inputs):
            if s.in_vrs:
                fmu.setFloat64(s.in_vrs, list(u))
            fmu.doStep(float(t), s.h)
            rows.append(fmu.getFloat64(s.out_vrs))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


# ------------------------------------------------------------------ the C host
def build_host(platform: str, out_dir: Path) -> Path:
    """host.c for one platform (pthreads on Linux; -static-libgcc for Windows)."""
    r = runner(platform)
    exe = out_dir / ("host.exe" if platform == "x86_64-windows" else f"host-{platform}")
    cmd = [r.compiler, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{fmpy_include()}",
           str(HERE / "host.c"), "-o", str(exe)]
    cmd += ["-static-libgcc"] if platform == "x86_64-windows" else ["-ldl", "-lpthread", "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def host_path(platform: str, p: Path) -> str:
    """A path as the host on that platform sees it (wine: Z:/...)."""
    return "Z:" + str(p.resolve()) if platform == "x86_64-windows" else str(p.resolve())


def run_host(platform: str, exe: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    r = runner(platform)
    env = dict(os.environ)
    if platform == "x86_64-windows":
        WINE_PREFIX.mkdir(parents=True, exist_ok=True)
        env.update(WINEDEBUG="-all", WINEPREFIX=str(WINE_PREFIX))
    return subprocess.run([*r.command, str(exe), *args], capture_output=True, text=True, timeout=timeout, env=env)


def host_jobs(platform: str, folder: Path, models: list[str]) -> tuple[Path, dict[str, Path]]:
    """A job file running every model's native FMI 2 binary for that platform on its scenario."""
    plat = native.platform(platform)
    lines, outs = [], {}
    for m in models:
        fmu = native_fmu(m, 2)
        d = unpack(fmu, folder / "fmu" / m)
        pf, sf = write_scenario(scenario(m), folder / "scenarios")
        out = folder / "out" / f"{m}.{platform}.txt"
        out.parent.mkdir(parents=True, exist_ok=True)
        lib = d / "binaries" / plat.fmi2 / f"{m}{plat.ext}"
        lines.append(" ".join([host_path(platform, lib), token_of(fmu), host_path(platform, pf),
                               host_path(platform, sf), host_path(platform, out)]))
        outs[m] = out
    jobs = folder / f"jobs.{platform}.txt"
    jobs.write_text("\n".join(lines) + "\n")
    return jobs, outs


# outputs that are residuals of a balance (zero up to integration error): their own magnitude
# is that error, so rounding of the terms they balance is judged on the terms' scale
RESIDUAL_SCALE = {("LegMechanics", "E_balance"): "E_total", ("VariableLoad", "E_balance"): "W_in"}


def rel_diff(a: np.ndarray, b: np.ndarray, model: str | None = None) -> float:
    """Largest difference relative to each output column's magnitude over the run (a residual
    output of RESIDUAL_SCALE: relative to the magnitude of the column it balances)."""
    scale = np.maximum(np.max(np.abs(a), axis=0), np.max(np.abs(b), axis=0)) if a.size else np.zeros(0)
    if model is not None and a.size:
        names = [v.name for v in table(model).outputs]
        for (m, out), ref in RESIDUAL_SCALE.items():
            if m == model:
                scale[names.index(out)] = scale[names.index(ref)]
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


_HOSTS: dict[str, Path] = {}
_HOST_DIR = Path(tempfile.mkdtemp(prefix="hl_native_hosts_"))


def host(platform: str) -> Path:
    """The host for that platform, built once per test session."""
    if platform not in _HOSTS:
        _HOSTS[platform] = build_host(platform, _HOST_DIR)
    return _HOSTS[platform]


_RUNS: dict[str, tuple[subprocess.CompletedProcess, dict[str, np.ndarray]]] = {}


def host_run_all(platform: str) -> tuple[subprocess.CompletedProcess, dict[str, np.ndarray]]:
    """Every model's scenario in the native FMI 2 FMU on that platform (one host process, once per session)."""
    if platform not in _RUNS:
        folder = _HOST_DIR / f"run-{platform}"
        jobs, outs = host_jobs(platform, folder, MODELS)
        r = run_host(platform, host(platform), "run", host_path(platform, jobs))
        _RUNS[platform] = (r, {m: read_outputs(o) for m, o in outs.items() if o.exists()})
    return _RUNS[platform]


_PYTHONFMU: dict[str, np.ndarray] = {}


def pythonfmu_outputs(model: str) -> np.ndarray:
    """The scenario in the pythonfmu FMU (build/fmus) through fmpy, once per session."""
    if model not in _PYTHONFMU:
        _PYTHONFMU[model] = run_fmi2_in_fmpy(build.FMU_DIR / f"{model}.fmu", scenario(model))
    return _PYTHONFMU[model]


def bad_run(platform: str, model: str, param: str, value: float, inp: str):
    """The host's error paths on one model: ({step: status}, [LOG lines])."""
    t = table(model)
    vr = {v.name: i for i, v in enumerate(t.variables)}
    fmu = native_fmu(model, 2)
    d = unpack(fmu, _HOST_DIR / "bad" / model)
    plat = native.platform(platform)
    lib = host_path(platform, d / "binaries" / plat.fmi2 / f"{model}{plat.ext}")
    r = run_host(platform, host(platform), "bad", lib, token_of(fmu), str(vr[param]), repr(value),
                 str(vr[inp]))
    if r.returncode:
        raise RuntimeError(r.stdout + r.stderr)
    status, logs = {}, []
    for line in r.stdout.splitlines():
        if line.startswith("STATUS "):
            _, what, code = line.split()
            status.setdefault(what, int(code))
        elif line.startswith("LOG "):
            logs.append(line)
    return status, logs
