"""`hydroleg bench` / `make bench`: speed figures, measured in one run, written to OUT/bench.json.

Never a test: it prints what it measured and exits 0.  Every time of our masters is their
loop alone (Result.loop_time_s, instantiation and initialisation left out, as the other
engines' figures leave out theirs).  Per default system (default_systems): its FMUs replayed
alone from C with their recorded inputs and the share of that limit its default master
reaches (system_limit).  Also
<system>_<master>_realtime_factor for hdu-step (1 ms) and leg-position
(0.25 ms, ten FMUs) under every master of ssp.master.MASTERS;
leg_position_{gauss_seidel,iterative}_large_step_{s,realtime_factor,nrmse_pct} (1 ms, with
the NRMSE against the monolithic reference); and
leg_position_{fmpy_ssp,libcosim}_over_ours; the same realtime factors with the
native FMUs (<system>_native_<master>_realtime_factor, native_over_pythonfmu_min);
native_instantiate_ms / pythonfmu_instantiate_ms (instantiate + initialise one
ServoValve, median).  Figures (hdu-step,
its default master Gauss-Seidel, 1 kHz communication step, 10 s simulated):
  hdu_wall_s_per_sim_s, hdu_realtime_factor (loop only) and
  hdu_realtime_factor_with_setup (instantiation and archive extraction too);
  per macro step: total, spent in the C cores, in the FMI calls (made as
  the hot loop makes them: from C through the shim's C fast path; their
  glue = FMI calls - C cores), in the master (the rest: loop, exchange,
  NaN checks, recording); hdu_c_share_pct; the same steps made by a plain
  Python Gauss-Seidel loop over the same FMI calls (python_loop_baseline: what a
  master written in Python costs; the masters themselves step in C only), and
  with every FMI call through pythonfmu as well (HYDROLEG_NO_FASTPATH=1), as
  macro_step_* and hdu_realtime_factor_* keys;
  c_hdu_explicit_us_per_step and hdu_core_explicit_over_stiff: the HDU core
  under its explicit scheme (solver_stiff = false, h_max 50 us) against its
  default Rosenbrock-W one, same recorded inputs, same run;
  hdu_c_vs_python_speedup: the same HDU equations, the same integrator (BS23)
  and tolerances, in pure Python (numpy) vs the C core, on the input sequence the
  co-simulation produced (ratio of times per step, one process, one run).
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

from hydroleg.fmus import build, table
from hydroleg.fmus.ccompile import load_core
from hydroleg.ssp.references.hdu import PythonHDU
from hydroleg.fmus.slave_base import CCore

from . import binding, kernel, packing
from .archive import open_ssp
from .master import CosimError, Simulation
from .reader import read_ssd

SIM_S = 10.0
STEP = 1e-3
HDU_MASTER = "gauss-seidel"   # hdu-step's default master (its SSD's default experiment)


def _core(model: str, params: dict) -> tuple[CCore, table.Table]:
    return load_core(model, params)


def _ssv_params(system: str, component: str) -> dict:
    with open_ssp(packing.ssp_path(system)) as folder:
        s = read_ssd(folder)
        return dict(next(c for c in s.components if c.name == component).parameter_values)


def with_env(fn, **env):
    """fn() with the environment switches ``env`` set (e.g. HYDROLEG_NO_FASTPATH="1")."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        return fn()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def measure_cosim(**env) -> tuple[dict, object]:
    """Best of REPEAT runs of the whole co-simulation (loop alone, and with setup), with the
    environment switches ``env``."""
    return with_env(_measure_cosim, **env)


def _python_loop_once() -> float:
    with open_ssp(packing.ssp_path("hdu-step")) as folder:
        sim = Simulation(read_ssd(folder))
        with sim.prepare(SIM_S, STEP, master=HDU_MASTER) as run:
            run.start()
            io, units, grid, observer = run.ex.io, run.units, run.grid, run.observer
            t0 = time.perf_counter()
            for k in range(grid.n_steps):
                t = grid.point(k)
                for u in units:
                    io.set_inputs(u, t)
                    io.do_step(u, t, grid.h)
                    io.get_outputs(u, t + grid.h)
                observer.step_complete(k + 1, grid.point(k + 1))
            return time.perf_counter() - t0


def python_loop_baseline(**env) -> dict:
    """hdu-step's steps made by a plain Python Gauss-Seidel loop over the masters' FMI calls
    (ssp/masters/io.py; rows recorded as the observer records them): the loop seconds, best of
    REPEAT, with the environment switches ``env``.  A baseline for what a master written in
    Python costs; the product's masters step in C only (ssp/kernel)."""
    return {"loop_s": with_env(lambda: best_of(_python_loop_once), **env)}


def _measure_cosim() -> tuple[dict, object]:
    best = None
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        with open_ssp(packing.ssp_path("hdu-step")) as folder:
            sim = Simulation(read_ssd(folder))
            r = sim.run(SIM_S, STEP, master=HDU_MASTER)
        total = time.perf_counter() - t0
        if best is None or r.loop_time_s < best[0]["loop_s"]:
            best = ({"loop_s": r.loop_time_s, "with_setup_s": total}, r)
    return best


REPEAT = 3  # each timing is the best of REPEAT runs (the machine is shared and noisy)


def best_of(fn) -> float:
    return min(fn() for _ in range(REPEAT))


def time_core_steps(make, inputs: np.ndarray, h: float) -> float:
    """Seconds per step spent in a C core: all recorded inputs in one hl_step_series call."""
    inputs = np.ascontiguousarray(inputs, dtype=float)

    def once():
        c = make()
        t0 = time.perf_counter()
        rc = c.step_series(0.0, h, inputs)
        dt = time.perf_counter() - t0
        if rc:
            raise RuntimeError(c.last_error())
        return dt / len(inputs)
    return best_of(once)


def time_fmi_calls(r, n_steps: int = 5000, from_c: bool = True) -> dict:
    """The FMI calls alone (setReal + doStep + getReal per FMU, as the master makes them:
    from C when the C hot loop runs, else from Python through ctypes)."""
    from fmpy import extract, read_model_description
    per = {}
    for model, comp, ins, outs in (("SignalSource", "reference", [], ["y"]),
                                   ("ForceController", "controller", ["F_ref", "F_meas"], ["u", "e_V", "u_int"]),
                                   ("VariableLoadHDU", "hdu", ["u"], ["F_out", "x_piston", "v_piston", "p1", "p2",
                                                                      "pL", "Q1", "Q2", "xv", "K_load", "B_load"])):
        path = build.FMU_DIR / f"{model}.fmu"
        md = read_model_description(path)
        inst = binding.load(extract(path), md, "b")
        inst.instantiate()
        inst.enter_initialization_mode(0.0)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        for name, value in _ssv_params("hdu-step", comp).items():   # the system's own parameters
            one = (binding.ValueReference * 1)(vr[name])
            if types[name] == "Boolean":
                inst.set_boolean(one, [bool(value)])
            else:
                inst.set_real(one, (ctypes.c_double * 1)(float(value)))
        inst.exit_initialization_mode()
        ivr = (binding.ValueReference * max(len(ins), 1))(*[vr[i] for i in ins])
        ovr = (binding.ValueReference * len(outs))(*[vr[o] for o in outs])
        ival = (ctypes.c_double * max(len(ins), 1))()
        oval = (ctypes.c_double * len(outs))()
        setr, dostep, getr = inst.set_real, inst.do_step, inst.get_real
        series = {"ForceController": ["controller.F_ref", "controller.F_meas"], "VariableLoadHDU": ["hdu.u"]}
        data = np.column_stack([r[s] for s in series.get(model, [])]) if ins else None
        def once():
            t0 = time.perf_counter()
            for k in range(n_steps):
                if ins:
                    for j in range(len(ins)):
                        ival[j] = data[k % len(data), j]
                    setr(ivr, ival, len(ins))
                dostep(k * STEP, STEP)
                getr(ovr, oval, len(outs))
            return (time.perf_counter() - t0) / n_steps

        def once_c():   # as the C hot loop makes them
            return kernel.time_unit((inst.handle, inst.version, inst.pointers()), ivr, ival, ovr, oval,
                                    data if ins else np.zeros((0, 0)), n_steps, STEP)
        per[model] = best_of(once_c if from_c else once)
        inst.terminate()
        inst.free_instance()
        inst.unload()
    return per


def other_engines(system: str = "hdu-step", step: float = STEP, sim_s: float = 5.0) -> dict:
    """Wall seconds per simulated second of the same archive in fmpy.ssp and libcosim (loop only).

    fmpy.ssp's time includes its setup, so it is taken as the difference of a
    (1 + sim_s) s and a 1 s run; libcosim times its simulate_until call alone, in
    its own process (see ssp/interop.py for why)."""
    import subprocess
    import sys
    import tempfile
    from .interop import run_fmpy_ssp
    path = packing.ssp_path(system)
    res = {}
    f1 = best_of(lambda: run_fmpy_ssp(path, 1.0, step).wall_time_s)
    f2 = best_of(lambda: run_fmpy_ssp(path, 1.0 + sim_s, step).wall_time_s)
    res["fmpy_ssp_wall_s_per_sim_s"] = (f2 - f1) / sim_s
    try:
        def lc():
            with tempfile.TemporaryDirectory() as td:
                p = subprocess.run([sys.executable, "-m", "hydroleg.ssp.interop", "libcosim", str(path), "--stop", str(sim_s),
                                    "--step", str(step), "--out", str(Path(td) / "lc.csv")], capture_output=True,
                                   text=True, check=True)
                return float(p.stdout.strip().rsplit("wall_time_s=", 1)[1])
        res["libcosim_wall_s_per_sim_s"] = best_of(lc) / sim_s
    except (subprocess.CalledProcessError, ImportError, IndexError, ValueError) as e:
        res["libcosim_error"] = str(e)[:200]
    return res


def leg_engine_ratios(sim_s: float = 1.0) -> dict:
    """leg-position (ten FMUs, 0.25 ms) in fmpy.ssp and libcosim over ours (Jacobi), one run."""
    step = 2.5e-4
    engines = other_engines("leg-position", step, sim_s)

    def once():
        with open_ssp(packing.ssp_path("leg-position")) as folder:
            return Simulation(read_ssd(folder)).run(sim_s, step, master="jacobi").loop_time_s
    ours_s = best_of(once) / sim_s
    return {"leg_position_fmpy_ssp_over_ours": engines["fmpy_ssp_wall_s_per_sim_s"] / ours_s,
            "leg_position_libcosim_over_ours": (engines["libcosim_wall_s_per_sim_s"] / ours_s
                                                if "libcosim_wall_s_per_sim_s" in engines else None)}


def realtime_factors() -> dict:
    """<system>_<master>_realtime_factor (pythonfmu FMUs) and <system>_native_<master>_realtime_factor
    (the native FMUs, same archive otherwise): simulated / wall seconds of the run loop, best of
    REPEAT, the two builds measured alternately in this run; native_over_pythonfmu_min: the
    smallest ratio of the two over every system and master (>= 1: native never slower)."""
    res, ratios = {}, []
    from .master import MASTERS
    for system, step, sim_s in (("hdu-step", 1e-3, 5.0), ("leg-position", 2.5e-4, 1.0)):
        for master in MASTERS:
            rt = {}
            for fmus_build in ("pythonfmu", "native"):   # (native-fmi3: the same C as native)
                def once():
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", RuntimeWarning)   # forced steps, counted in stats
                        with open_ssp(packing.ssp_path(system, fmus_build)) as folder:
                            return Simulation(read_ssd(folder)).run(sim_s, step, master=master).loop_time_s
                tag = "" if fmus_build == "pythonfmu" else "native_"
                key = f"{system.replace('-', '_')}_{tag}{master.replace('-', '_')}_realtime_factor"
                try:
                    loop_s = best_of(once)
                    res[key] = rt[fmus_build] = sim_s / loop_s
                    res[key.replace("_realtime_factor", "_us_per_step")] = loop_s / round(sim_s / step) * 1e6
                except CosimError as e:   # reported, not hidden: the figure is missing for a reason
                    res[key] = None
                    res[key.replace("_realtime_factor", "_error")] = str(e).splitlines()[0][:200]
            if len(rt) == 2:
                ratios.append(rt["native"] / rt["pythonfmu"])
    res["native_over_pythonfmu_min"] = min(ratios) if ratios else None
    return res


LARGE_STEP = 1e-3   # s: the leg's largest step within 1 % of its reference under Gauss-Seidel (sweep-cosim-step)


def leg_large_step(step: float = LARGE_STEP, sim_s: float = 1.0, master: str = "gauss-seidel") -> dict:
    """leg-position under ``master`` (Gauss-Seidel, iterative) at ``step`` (the lines' impedances
    set for it, as the accuracy studies do): its realtime factor (loop alone, best of REPEAT)
    and its NRMSE against the monolithic reference (cosim-accuracy's run_one), so the figure
    states the accuracy it was bought at."""
    from .experiments import RunContext, cosim_accuracy as ca
    from .experiments.leg_accuracy import tlm_overrides
    nrmse = ca.run_one(RunContext(), "leg", master, step, ca.reference("leg")).nrmse

    def once():
        with open_ssp(packing.ssp_path("leg-position")) as folder:
            sim = Simulation(read_ssd(folder), parameters=tlm_overrides(step))
            return sim.run(sim_s, step, master=master).loop_time_s
    loop_s = best_of(once)
    key = f"leg_position_{master.replace('-', '_')}_large_step"
    return {f"{key}_s": step, f"{key}_realtime_factor": sim_s / loop_s, f"{key}_nrmse_pct": nrmse}


def iterating_system(system: str = "leg-support-imc", step: float = 2.5e-4, sim_s: float = 0.5) -> dict:
    """The iterative master where it has something to iterate (on leg-position it has not, the
    cylinders' rod inputs being start-of-step values: there it is Gauss-Seidel): realtime
    factor (loop alone, best of REPEAT) and passes per step."""
    key = system.replace("-", "_") + "_iterative"
    passes = []

    def once():
        with open_ssp(packing.ssp_path(system)) as folder:
            r = Simulation(read_ssd(folder)).run(sim_s, step, master="iterative")
        passes.append(r.stats["iterations"] / r.stats["accepted"])
        return r.loop_time_s
    loop_s = best_of(once)
    return {f"{key}_realtime_factor": sim_s / loop_s, f"{key}_passes_per_step": passes[-1]}


# Every default system: its default master and step (those of its experiments, as in the
# co-simulation accuracy study), N_LIMIT_STEPS communication steps.
N_LIMIT_STEPS = 4000


def default_systems() -> list[tuple[str, str, float]]:
    """(system, default master, default step) of every system with a monolithic reference."""
    from .experiments.cosim_accuracy import CHECKS, STUDIES, study, system_defaults
    return [(study(n).system, *system_defaults(n)) for n in (*STUDIES, *CHECKS)]


def _replay_once(sim: Simulation, r, master: str, step: float) -> dict:
    """Seconds per step of each FMU of ``sim`` alone: instantiated and initialised as
    ``master`` does it (Simulation.prepare, PreparedRun.start), then setReal + doStep + getReal
    from C (kernel.time_unit) with the inputs it received in the run ``r`` (row k + 1 holds
    what was set for step k)."""
    import ctypes
    n = len(r.time) - 1
    run = sim.prepare(n * step, step, master)
    per = {}
    try:
        run.start()
        for u in run.units:
            p = u.ports
            series = (np.column_stack([r[f"{u.name}.{c}"][1:] for c in p.real_in]) if p.n_real_in
                      else np.zeros((0, 0)))
            in_buf = (ctypes.c_double * max(p.n_real_in, 1))()
            out_buf = (ctypes.c_double * p.n_real_out)()
            per[u.name] = kernel.time_unit(kernel.fmi_of(u), p.in_vr, in_buf, p.out_vr, out_buf, series, n, step)
    finally:
        run.close()
    return per


def system_limit(system: str, master: str, step: float, master_keys: bool = True) -> dict:
    """Per system: its FMUs replayed alone (best of REPEAT each, summed) and the loop of its
    default master (best of REPEAT), measured alternately: <sys>_fmus_alone_us_per_step,
    <sys>_share_of_limit (the one over the other), ...; with ``master_keys`` also
    <sys>_<master>_us_per_step and _realtime_factor (N_LIMIT_STEPS steps)."""
    key = system.replace("-", "_")
    m = master.replace("-", "_")
    n = N_LIMIT_STEPS
    with open_ssp(packing.ssp_path(system)) as folder:
        sim = Simulation(read_ssd(folder))
        runs, per = [], {}
        for _ in range(REPEAT):   # alternately, so that both see the same load of the machine
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                runs.append(sim.run(n * step, step, master=master))
            for name, dt in _replay_once(sim, runs[-1], master, step).items():
                per[name] = min(dt, per.get(name, dt))
        r = min(runs, key=lambda x: x.loop_time_s)
    loop_s = r.loop_time_s / n
    alone = sum(per.values())
    res = {f"{key}_default_master": master, f"{key}_step_s": step,
           f"{key}_fmus_alone_us_per_step": alone * 1e6,
           f"{key}_fmus_alone_us_per_step_by_fmu": {k: v * 1e6 for k, v in per.items()},
           f"{key}_share_of_limit": alone / loop_s,
           f"{key}_master_overhead_us_per_fmu_step": (loop_s - alone) * 1e6 / len(per),
           f"{key}_setup_ms": (r.wall_time_s - r.loop_time_s) * 1e3}
    if master_keys:
        res[f"{key}_{m}_us_per_step"] = loop_s * 1e6
        res[f"{key}_{m}_realtime_factor"] = step / loop_s
    return res


def limits(rtf: dict) -> dict:
    """system_limit of every default system; the <sys>_<master> keys that ``rtf``
    (realtime_factors, every master on hdu-step and leg-position) has are kept from there."""
    res = {}
    for system, master, step in default_systems():
        have = f"{system.replace('-', '_')}_{master.replace('-', '_')}_us_per_step" in rtf
        res.update(system_limit(system, master, step, master_keys=not have))
    return res


def instantiate_ms(build: str, model: str = "ServoValve", n: int = 30) -> float:
    """Median milliseconds of fmi2Instantiate + setupExperiment + enter/exitInitializationMode of one
    FMU (library loaded once; each instance terminated and freed after)."""
    from fmpy import extract, read_model_description
    path = packing.fmu_dir(build) / f"{model}.fmu"
    md = read_model_description(path)
    inst = binding.load(extract(path), md, "i")
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        inst.instantiate()
        inst.enter_initialization_mode(0.0)
        inst.exit_initialization_mode()
        times.append(time.perf_counter() - t0)
        inst.terminate()
        inst.free_instance()
    inst.unload()
    return float(np.median(times) * 1e3)


# the VariableLoadHDU's explicit scheme, as before solver_stiff (components/common/README.md)
EXPLICIT_HDU = {"solver_stiff": False, "solver_h_max": 5e-5}


def python_vs_c_hdu(hdu_params: dict, t_hdu, u_hdu) -> tuple[float, float]:
    """Seconds per step of the pure Python port of the HDU core and of the C core: same
    equations, integrator, tolerances and (the co-simulation's recorded) inputs."""
    n_py = 300
    hdu_params = {**hdu_params, **EXPLICIT_HDU}    # the port's scheme: BS23
    p = {v.name: float(hdu_params.get(v.name, v.start)) for v in t_hdu.parameters}

    def python_once():
        py = PythonHDU(p)
        t0 = time.perf_counter()
        for k in range(n_py):
            py.step(k * STEP, STEP, float(u_hdu[k, 0]))
        return (time.perf_counter() - t0) / n_py
    py_s = best_of(python_once)
    c_first_s = time_core_steps(lambda: _core("VariableLoadHDU", hdu_params)[0], u_hdu[:n_py], STEP)
    return py_s, c_first_s


def sweep_rates(n_cases: int = 200, stop: float = 0.05, repeat: int = 3) -> dict:
    """Cases per second of a sweep (hdu-step, ``n_cases`` short cases, a Kp grid) on a warm
    LocalCluster of 1 and of 2 worker processes, both open, measured alternately ``repeat``
    times (best of each: both see the same load of the machine), and the sweep's overhead per
    case on 1 worker over the same cases run in this process by the worker's own code (cached
    Simulation)."""
    from .sweeps import open_client, sweep
    from .sweeps.worker import CaseRunner
    path = str(packing.ssp_path("hdu-step", "pythonfmu"))
    vary = {"controller.Kp": [0.4 + 1e-3 * i for i in range(n_cases)]}
    clients = {n: open_client(workers=n) for n in (1, 2)}
    best = {1: math.inf, 2: math.inf}
    try:
        for n, (client, _, _) in clients.items():
            sweep(path, stop, STEP, vary={"controller.Kp": [0.5] * 4 * n}, outputs=["hdu.F_out"], client=client,
                  progress=False)                      # warm: every worker has its Simulation
        for _ in range(repeat):
            for n, (client, _, _) in clients.items():
                t0 = time.perf_counter()
                sweep(path, stop, STEP, vary=vary, outputs=["hdu.F_out"], client=client, progress=False)
                best[n] = min(best[n], (time.perf_counter() - t0) / n_cases)
    finally:
        for _, cleanup, _ in clients.values():
            cleanup()
    runner = CaseRunner()
    try:
        runner.run_case(path, {"controller.Kp": 0.5}, stop, STEP, "jacobi", ["hdu.F_out"])
        t0 = time.perf_counter()
        for kp in vary["controller.Kp"]:
            runner.run_case(path, {"controller.Kp": kp}, stop, STEP, "jacobi", ["hdu.F_out"])
        local = (time.perf_counter() - t0) / n_cases
    finally:
        runner.close()
    return {"sweep_cases_per_s_1_worker": 1.0 / best[1], "sweep_cases_per_s_2_workers": 1.0 / best[2],
            "sweep_speedup_2_over_1_workers": best[1] / best[2],
            "sweep_case_in_process_ms": local * 1e3, "sweep_per_case_overhead_ms": (best[1] - local) * 1e3}


def main(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    cos, r = measure_cosim()
    n = int(round(SIM_S / STEP))
    per_step = cos["loop_s"] / n
    # C cores with the recorded inputs of the same run
    hdu_params = _ssv_params("hdu-step", "hdu")
    ctl_params = _ssv_params("hdu-step", "controller")
    src_params = _ssv_params("hdu-step", "reference")
    _, t_hdu = _core("VariableLoadHDU", hdu_params)
    u_hdu = r["hdu.u"][1:].reshape(-1, 1)
    u_ctl = np.column_stack([r["controller.F_ref"][1:], r["controller.F_meas"][1:]])
    c_hdu_s = time_core_steps(lambda: _core("VariableLoadHDU", hdu_params)[0], u_hdu, STEP)
    c_hdu_explicit_s = time_core_steps(lambda: _core("VariableLoadHDU", {**hdu_params, **EXPLICIT_HDU})[0],
                                       u_hdu, STEP)
    c_ctl_s = time_core_steps(lambda: _core("ForceController", ctl_params)[0], u_ctl, STEP)
    c_src_s = time_core_steps(lambda: _core("SignalSource", src_params)[0], np.zeros((n, 0)), STEP)
    c_total = c_hdu_s + c_ctl_s + c_src_s
    py_s, c_first_s = python_vs_c_hdu(hdu_params, t_hdu, u_hdu)
    from_c = True   # the masters step in C (ssp/kernel)
    fmi = time_fmi_calls(r, from_c=from_c)
    fmi_total = sum(fmi.values())
    # the same run with the hot loop in Python, and with every FMI call in Python as well
    py_loop = python_loop_baseline()
    py_all = python_loop_baseline(HYDROLEG_NO_FASTPATH="1")
    engines = other_engines()
    leg_engines = leg_engine_ratios()
    rtf = realtime_factors()
    lim = limits(rtf)
    large = {**leg_large_step(), **leg_large_step(master="iterative"), **iterating_system()}
    sweeps = sweep_rates()
    inst = {"native_instantiate_ms": instantiate_ms("native"), "pythonfmu_instantiate_ms": instantiate_ms("pythonfmu")}
    ours_s = cos["loop_s"] / SIM_S
    res = {
        "system": "hdu-step", "master": HDU_MASTER, "step_s": STEP, "simulated_s": SIM_S,
        "hdu_wall_s_per_sim_s": cos["loop_s"] / SIM_S,
        "hdu_realtime_factor": SIM_S / cos["loop_s"],
        "hdu_realtime_factor_with_setup": SIM_S / cos["with_setup_s"],
        "macro_step_us": per_step * 1e6,
        "hot_loop": "C (ssp/kernel)",
        "macro_step_python_loop_us": py_loop["loop_s"] / n * 1e6,
        "macro_step_all_python_us": py_all["loop_s"] / n * 1e6,
        "hdu_realtime_factor_python_loop": SIM_S / py_loop["loop_s"],
        "hdu_realtime_factor_all_python": SIM_S / py_all["loop_s"],
        "c_cores_us_per_step": c_total * 1e6,
        "c_hdu_us_per_step": c_hdu_s * 1e6,
        "c_hdu_explicit_us_per_step": c_hdu_explicit_s * 1e6,
        "hdu_core_explicit_over_stiff": c_hdu_explicit_s / c_hdu_s,
        "fmi_calls_us_per_step": fmi_total * 1e6,
        "fmi_calls_us_per_step_by_fmu": {k: v * 1e6 for k, v in fmi.items()},
        "fmi_glue_us_per_step": (fmi_total - c_total) * 1e6,
        "master_us_per_step": (per_step - fmi_total) * 1e6,
        "master_overhead_us_per_fmu_step": (per_step - fmi_total) * 1e6 / 3,
        "hdu_fmpy_ssp_over_ours": engines["fmpy_ssp_wall_s_per_sim_s"] / ours_s,
        "hdu_libcosim_over_ours": (engines["libcosim_wall_s_per_sim_s"] / ours_s
                                   if "libcosim_wall_s_per_sim_s" in engines else None),
        "engines_wall_s_per_sim_s": {"ours": ours_s, **{k: v for k, v in engines.items() if k.endswith("sim_s")}},
        "hdu_c_share_pct": c_total / per_step * 100.0,
        "python_hdu_us_per_step": py_s * 1e6,
        "c_hdu_first_300_steps_us_per_step": c_first_s * 1e6,
        "hdu_c_vs_python_speedup": py_s / c_first_s,
        "variable_load_hdu_c_vs_python_speedup": py_s / c_first_s,   # <component>_c_vs_python_speedup
        **leg_engines,
        **rtf,
        **lim, **large,
        **sweeps,
        **inst,
        "pythonfmu_over_native_instantiate": inst["pythonfmu_instantiate_ms"] / inst["native_instantiate_ms"],
        "machine": f"{platform.machine()} {platform.python_implementation()} {platform.python_version()}",
    }
    (out / "bench.json").write_text(json.dumps(res, indent=2) + "\n")
    w = max(len(k) for k in res)
    for k, v in res.items():
        if isinstance(v, dict):
            v = ", ".join(f"{a} {b:.4g}" for a, b in v.items())
        elif isinstance(v, float):
            v = f"{v:.4g}"
        print(f"{k.ljust(w)}  {v}")
    print(f"\nwrote {out / 'bench.json'}")
    return 0
