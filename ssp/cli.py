"""The `hydroleg` command line (stable contract: see README.md, "Command line").

  hydroleg list
  hydroleg build
  hydroleg run NAME|all [--out DIR] [--master M] [--step H] [--fmus pythonfmu|native|native-fmi3]
                        [--full] [--scheduler tcp://HOST:PORT]
                        [--rtol R --atol A --min-step H0 --max-step H1]
  hydroleg simulate SYSTEM.ssp --stop T --step H [--master M] [--out results.csv]
                                [--param component.variable=value ...]
                                [--rtol R --atol A --min-step H0 --max-step H1]
  hydroleg sweep SYSTEM.ssp|NAME --stop T --step H [--master M] [--vary comp.var=v1,v2,... ...]
                [--sample comp.var=lo:hi ... --samples N --seed S] [--oat comp.var=lo[:base]:hi ...]
                --output comp.var [comp.var ...] [--reference REF.csv] [--chunk K]
                [--workers N | --scheduler tcp://HOST:PORT] [--out DIR] [--resume]
  hydroleg report DIR
  hydroleg bench [--out DIR]
  hydroleg soak [--system NAME] [--minutes M] [--step H] [--out DIR]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .masters import MASTERS, MODES   # the one registry (light: no numpy / fmpy)
from .packing import BUILDS          # the FMU builds (--fmus)


def _experiments():
    from .experiments import REGISTRY
    return REGISTRY


def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    return float(text)


def cmd_list(args) -> int:
    for name, e in _experiments().items():
        print(f"{name:20s} {e.summary}")
    print("\nthe systems they run: hydroleg systems; a system's parameters and signals: hydroleg params SYSTEM")
    return 0


def cmd_systems(args) -> int:
    from .discovery import systems, systems_table
    print(systems_table(systems(_experiments())))
    print("\nparameters and signals: hydroleg params SYSTEM [COMPONENT] [--inputs | --outputs]; "
          "the experiments: hydroleg list")
    return 0


def cmd_params(args) -> int:
    from .discovery import parameters, signals, table
    from .reader import SSPError
    _ensure_built()
    try:
        if args.inputs or args.outputs:
            print(table(signals(args.system, "input" if args.inputs else "output", args.component, args.fmus),
                        signals_only=True))
        else:
            print(table(parameters(args.system, args.component, args.fmus)))
    except SSPError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def _add_discovery(sub) -> None:
    sub.add_parser("systems", help="list the shipped systems: description, components, default experiment"
                   ).set_defaults(fn=cmd_systems)
    p = sub.add_parser("params", help="a system's (or an .ssp / .fmu file's) parameters with value, unit, range, "
                       "description and where the value comes from; --inputs / --outputs: its signals")
    p.add_argument("system", help="a shipped system's name, an .ssp archive or an .fmu")
    p.add_argument("component", nargs="?", default=None, help="only this component")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--inputs", action="store_true", help="the input signals (and what feeds each)")
    g.add_argument("--outputs", action="store_true", help="the output signals (and what each feeds)")
    p.add_argument("--fmus", choices=BUILDS, default="pythonfmu",
                   help="with a system name: which build's archive (default pythonfmu)")
    p.set_defaults(fn=cmd_params)


def cmd_build(args) -> int:
    from .packing import build_everything
    build_everything()
    return 0


def _ensure_built() -> None:
    from . import packing
    if not all(packing.is_built(b) for b in packing.BUILDS):
        from .packing import build_everything
        build_everything()


def print_checked(outcomes) -> None:
    """The checked metrics (paper, ours, ratio, check): with several experiments, those with a
    paper value and any that failed, the count of the others; every metric is in OUT/summary.md."""
    from .report import metric_rows
    rows = [("experiment", "metric", "paper", "ours", "ratio", "check")]
    quiet = 0
    for o in outcomes:
        summary = {"experiment": o.name, "metrics": o.metrics, "paper": o.paper, "tolerance": o.tolerance}
        for r in metric_rows(summary):
            if not r["check"]:
                continue
            if len(outcomes) > 3 and r["paper"] == "-" and r["check"] == "ok":
                quiet += 1
                continue
            rows.append((r["experiment"], r["metric"], r["paper"], r["ours"], r["ratio"], r["check"]))
    if len(rows) == 1 and not quiet:
        print("no checked metrics")
        return
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for i, r in enumerate(rows):
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
        if i == 0:
            print("  ".join("-" * w for w in widths))
    if quiet:
        print(f"(and {quiet} more checked metrics without a paper value, all ok: in summary.md)")


def _warning_lines(caught) -> list[str]:
    """The distinct warnings an experiment raised (the masters' RuntimeWarnings), in order."""
    seen = []
    for w in caught:
        line = f"{w.category.__name__}: {w.message}"
        if line not in seen:
            seen.append(line)
    return seen


def _run_experiment(exp, out: Path, args, opts: dict):
    """One experiment in a context of its own (common.RunContext: --fmus, the master options
    ``opts``, --full / --scheduler, a fresh trust collector), its warnings recorded into its
    notes (summary.json, the report) instead of printed with their source lines; into a fresh
    temporary folder that replaces OUT/NAME only when it succeeded (a failed run leaves the
    earlier results)."""
    import shutil
    import warnings
    from .experiments import RunContext, Sweeps
    tmp = out / f".{exp.name}.running-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    ctx = RunContext(tmp, build=args.fmus, master_options=opts, sweeps=Sweeps(args.full, args.scheduler))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            o = exp(ctx, master=args.master, step=args.step)
        o.energy, o.plausibility = ctx.trust.summary()
        o.fmus = args.fmus
        found = _warning_lines(caught)
        if found:
            o.notes["warnings"] = found
        o.write(tmp)
        shutil.rmtree(out / exp.name, ignore_errors=True)
        os.replace(tmp, out / exp.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return o, found


def _experiment_line(o, found, width: int) -> str:
    """NAME, checks passed / checked, wall time, and what it ran with (master, step, FMU build)."""
    checked = [k for k, t in o.tolerance.items() if t is not None]
    bad = len(o.failures())
    step = "" if not isinstance(o.step_s, (int, float)) else f", step {o.step_s:g} s"
    line = (f"{o.name:<{width}}  {f'{len(checked) - bad}/{len(checked)}':>5} checks ok"
            f"{f'  ({bad} FAIL)' if bad else ''}  {o.wall_time_s:7.2f} s wall  "
            f"(master {o.master}{step or ', each system its own step'}, {o.fmus} FMUs)")
    if found:   # one line at most; all of them are in summary.json's notes and the report
        first = found[0].split(": ", 1)[-1]
        first = first if len(first) <= 80 else first[:77] + "..."
        line += f"\n{'':<{width}}  {len(found)} warning(s), in summary.json: {first}"
    return line


def _check_options(opts: dict, master: str) -> None:
    """ValueError naming the flags among ``opts`` (not None) that ``master`` does not use."""
    from .master import options_for
    unused = [k for k, v in opts.items() if v is not None and k not in options_for(master, opts)]
    if unused:
        flags = ", ".join("--" + k.replace("_", "-") for k in unused)
        raise ValueError(f"{flags} do(es) not apply to --master {master} "
                         "(--rtol/--atol: iterative, adaptive, ecco; --min-step/--max-step: adaptive, ecco; "
                         "--coupling: adaptive)")


def _master_options(args, master: str | None) -> dict | None:
    """--rtol/--atol (iterative, adaptive), --min-step/--max-step/--coupling (adaptive); None
    after printing the reason when one was given for a master that does not use it (without
    --master: checked against the system's master when the run starts, _announce)."""
    opts = {"rtol": args.rtol, "atol": args.atol, "min_step": args.min_step, "max_step": args.max_step,
            "coupling": args.coupling}
    if master is not None:
        try:
            _check_options(opts, master)
        except ValueError as e:
            print(f"hydroleg: {e}", file=sys.stderr)
            return None
    return {k: v for k, v in opts.items() if v is not None}


def cmd_run(args) -> int:
    opts = _master_options(args, args.master)
    if opts is None:
        return 2
    exps = _experiments()
    names = list(exps) if args.name == "all" else [args.name]
    for n in names:
        if n not in exps:
            from .names import unknown
            print(f"hydroleg: {unknown('experiment', n, exps)}; `hydroleg list` shows them", file=sys.stderr)
            return 2
    return _run_named(exps, names, args, opts)


def _run_named(exps, names: list[str], args, opts: dict) -> int:
    from .master import CosimError
    _ensure_built()
    out = Path(args.out)
    outcomes = []
    from tqdm import tqdm
    bar = tqdm(names, file=sys.stderr, unit="exp", leave=False, dynamic_ncols=True,
               disable=None if args.name == "all" else True)   # None: off when stderr is not a TTY
    width = max(len(n) for n in names)
    for n in bar:
        bar.set_description(n)
        try:
            o, found = _run_experiment(exps[n], out, args, opts)
        except CosimError as e:
            bar.close()
            print(f"hydroleg: {n}: {e}", file=sys.stderr)
            return 1
        except ValueError as e:
            bar.close()
            print(f"hydroleg: {n}: {e}", file=sys.stderr)
            return 2
        outcomes.append(o)
        tqdm.write(_experiment_line(o, found, width), file=sys.stdout)
    bar.close()
    print()
    print_checked(outcomes)
    from .report import write_all
    md, page = write_all(out)
    failed = sum(len(o.failures()) for o in outcomes)
    if failed:
        print(f"\n{failed} checked metric(s) outside their band (FAIL above)")
    print(f"\nevery metric: {out / md.name}\nreport:       {out / page.name}")
    return 0


def cmd_report(args) -> int:
    from .report import write_all
    out = Path(args.dir)
    if not any(out.glob("*/summary.json")):
        print(f"hydroleg: {out} holds no NAME/summary.json (write them with `hydroleg run`)", file=sys.stderr)
        return 2
    md, page = write_all(out)
    print(f"every metric: {out / md.name}\nreport:       {out / page.name}")
    return 0


def _system_archive(text: str, build: str) -> str:
    """SYSTEM.ssp as given, or a system's name (`hydroleg simulate hdu-step ...`): its built
    archive of the build --fmus names; ValueError naming the closest systems otherwise."""
    from . import packing
    from .names import unknown
    if Path(text).is_file():
        return text
    if text.endswith(".ssp") or os.sep in text:
        raise ValueError(f"no such SSP archive: {text}")
    if text not in packing.names():
        raise ValueError(unknown("system", text, packing.names(), "(neither one of ours nor an .ssp file)")
                         + "; `hydroleg list` shows the experiments")
    _ensure_built()
    return str(packing.ssp_path(text, build))


def _parse_params(items) -> dict:
    """--param component.variable=value ... as a dict; ValueError with the reason."""
    params = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--param wants component.variable=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            params[k.strip()] = _parse_value(v)
        except ValueError:
            raise ValueError(f"--param {k}: {v!r} is not a number or true/false") from None
    return params


def _parse_multipliers(items) -> dict:
    mults = {}
    for item in items or []:
        k, _, v = item.partition("=")
        if not v.strip().isdigit():
            raise ValueError(f"--multiplier wants component=N, got {item!r}")
        mults[k.strip()] = int(v)
    return mults


def _announce(label: str, args=None):
    """The first line of a run: what it runs with (RunSettings.describe); with the command's
    arguments, their tolerance options checked against the master that runs (ValueError)."""
    def on_start(settings, fmus):
        if args is not None and args.master is None:
            opts = {k: getattr(args, k) for k in ("rtol", "atol", "min_step", "max_step", "coupling")}
            _check_options(opts, settings.master)
        print(f"{label}: {settings.describe(fmus)}", flush=True)
    return on_start


def cmd_simulate(args) -> int:
    from .master import CosimError, simulate_ssp
    try:
        label = args.system
        args.system = _system_archive(args.system, args.fmus)
        params, mults = _parse_params(args.param), _parse_multipliers(args.multiplier)
        from .metrics import parse
        specs = [parse(m) for m in args.metric or ()]
    except ValueError as e:
        print(f"hydroleg: {e}", file=sys.stderr)
        return 2
    opts = _master_options(args, args.master)
    if opts is None:
        return 2
    import warnings
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = simulate_ssp(args.system, stop_time=args.stop, step_size=args.step, master=args.master,
                                  parameters=params, multipliers=mults or None, energy_tol=args.energy_tol,
                                  strict=args.strict, on_start=_announce(label, args), **opts)
        values = _study_metrics(result, specs)
        if args.out:   # X.csv and X.json (docs/cli.md): what ran, the units, the verdict, the metrics
            result.to_csv(args.out, extra={"system": label, "parameters": params,
                                           "wall_time_s": result.wall_time_s, "metrics": values})
    except CosimError as e:
        print(f"hydroleg: {e}", file=sys.stderr)
        for line in _warning_lines(caught):
            print(f"warning: {line.split(': ', 1)[-1]}", file=sys.stderr)
        _write_partial(getattr(e, "result", None), args.out)
        return 3 if args.strict and str(e).startswith("--strict") else 1
    except (ValueError, FileNotFoundError, OSError) as e:
        print(f"hydroleg: {e}", file=sys.stderr)
        return 2
    print(f"simulated {result.time[-1] - result.time[0]:g} s in {result.wall_time_s:.3f} s wall; "
          f"{len(result.columns)} connectors{' -> ' + args.out if args.out else ''}")
    _print_master_stats(result)
    for name, value in values.items():
        print(f"{name} = {value:.6g}")
    return _report_trust(result, _warning_lines(caught), args)


def _write_partial(partial, out) -> None:
    """The rows recorded before an error, next to --out (which keeps an earlier run's CSV)."""
    if partial is None or not out:
        return
    path = Path(out).with_suffix(".partial.csv")
    partial.to_csv(path)
    print(f"hydroleg: wrote the {len(partial.time)} rows recorded before the error to {path}", file=sys.stderr)


def _study_metrics(result, specs) -> dict:
    """--metric: each study metric's values from the run (ssp/metrics.py); ValueError naming an
    unknown signal with the recorded ones."""
    import numpy as np
    from .names import unknown

    def series(name):
        if name not in result:
            raise ValueError(unknown("signal", name, result.columns, "(in --metric)"))
        return np.asarray(result[name], dtype=float)
    out = {}
    for m in specs:
        out.update(m.compute(np.asarray(result.time, dtype=float), series))
    return out


def _print_master_stats(result) -> None:
    st, master = result.stats, result.meta.get("master")
    if master == "adaptive":
        print(f"adaptive: {st['accepted']} steps accepted, {st['rejected']} rejected; above tolerance: "
              f"{st['forced']} at min_step, {st['stalled']} stalled; step {st['h_min']:.3g} .. {st['h_max']:.3g} s; "
              f"{st['coupling']} passes"
              + (f"; limited by {', '.join(st['limiting'])}" if st.get("limiting") else ""))
    if master == "ecco":
        res = ", ".join(f"'{b}' {st['bond_residual_J'][b]:.3g} J of {st['bond_transferred_J'][b]:.3g} J"
                        for b in st["bonds"])
        print(f"ecco: {st['accepted']} steps, step {st['h_min']:.3g} .. {st['h_max']:.3g} s; "
              f"energy residual per bond (sub-steps): {res}")


def _report_trust(result, found: list[str], args) -> int:
    """The power bonds' residuals (one line), then every warning of the run: the masters', the
    energy residuals above --energy-tol and the components' plausibility warnings; with
    --strict any of the last two is exit code 3."""
    bonds = result.energy.get("bonds", {})
    if bonds:
        worst = max(bonds.values(), key=lambda b: b["residual_rel_system"])
        print(f"energy: {len(bonds)} power bond(s), largest residual {100 * worst['residual_rel_system']:.3g} % "
              f"of the energy transferred ('{worst['bond']}', {worst['residual_J']:.3g} J; "
              f"{100 * worst['residual_rel']:.3g} % of its own; tolerance {100 * args.energy_tol:g} %)")
    for line in found:
        print(f"warning: {line.split(': ', 1)[-1]}", file=sys.stderr)
    v = result.verdict
    if v is not None and v.status == "diverged":
        print(f"hydroleg: the result DIVERGED: {v.message}", file=sys.stderr)
        return 4 if args.strict else 0
    untrusted = bool(result.energy.get("above_tolerance")) or bool(result.plausibility)
    if args.strict and untrusted:
        print("hydroleg: --strict: the result did not pass its energy / plausibility checks", file=sys.stderr)
        return 3
    return 0


def cmd_sweep(args) -> int:
    from .sweeps import parse_oat, parse_sample, parse_vary, sweep
    opts = _master_options(args, args.master)
    if opts is None:
        return 2
    try:
        vary, sample, oat = parse_vary(args.vary), parse_sample(args.sample), parse_oat(args.oat)
        reference = _reference_columns(args.reference) if args.reference else None
    except (ValueError, OSError) as e:
        print(f"hydroleg: {e}", file=sys.stderr)
        return 2
    if not (vary or sample or oat):
        print("hydroleg: sweep needs --vary, --sample or --oat", file=sys.stderr)
        return 2
    if args.workers is not None and args.scheduler:
        print("hydroleg: --workers and --scheduler exclude each other", file=sys.stderr)
        return 2
    import warnings
    try:
        label = args.system
        args.system = _system_archive(args.system, args.fmus)
        with warnings.catch_warnings(record=True):     # counted in summary.json, one line below
            warnings.simplefilter("always")
            r = sweep(args.system, args.stop, args.step, args.master, vary=vary, sample=sample,
                      samples=args.samples, seed=args.seed, outputs=args.output, workers=args.workers,
                      scheduler=args.scheduler, out=Path(args.out), resume=args.resume, oat=oat,
                      reference=reference, chunk=args.chunk, on_start=_announce(f"sweep {label}", args), **opts)
    except (ValueError, FileNotFoundError, OSError) as e:
        print(f"hydroleg: {e}", file=sys.stderr)
        return 2
    s = r.summary
    cost = (f"; first case {s['first_case_s'] * 1e3:.1f} ms, then {s['per_case_after_first_s'] * 1e3:.1f} ms per case"
            if s.get("first_case_s") is not None and s.get("per_case_after_first_s") is not None else "")
    print(f"sweep: {s['cases']} cases ({s['ok']} ok, {s['warning']} warning, {s['diverged']} diverged, "
          f"{s['failed']} failed, {s['resumed']} resumed) in "
          f"{s['wall_time_s']:.2f} s wall on {s['cluster']}{cost} -> {args.out}/cases.parquet")
    if s.get("cases_with_warnings"):
        print(f"sweep: {s['cases_with_warnings']} case(s) raised warnings (summary.json); the first: "
              f"{s['warnings'][0]}")
    return 0


def _reference_columns(path: str) -> dict:
    """A result CSV (time first) as {'time': t, column: values}."""
    from .recorder import read_csv
    r = read_csv(path)
    return {"time": r.time, **{c: r[c] for c in r.columns}}


def cmd_bench(args) -> int:
    """The benchmarks into OUT/bench.json; a folder that holds a run's experiments gets its
    report written again, now with the speed section (whichever ran first)."""
    from .bench import main
    _ensure_built()
    rc = main(Path(args.out))
    if rc == 0 and any(Path(args.out).glob("*/summary.json")):
        from .report import write_all
        for path in write_all(Path(args.out)):
            print(f"rewrote {path}")
    return rc


def cmd_soak(args) -> int:
    from .soak import main
    _ensure_built()
    return main(Path(args.out), system=args.system, minutes=args.minutes, step=args.step)


def _add_tolerance_options(p) -> None:
    p.add_argument("--rtol", type=float, default=None,
                   help="relative tolerance (iterative: 1e-8, adaptive: 1e-3 by default)")
    p.add_argument("--atol", type=float, default=None,
                   help="absolute tolerance, in each signal's unit (iterative: 1e-10, adaptive: 1e-6)")
    p.add_argument("--min-step", dest="min_step", type=float, default=None,
                   help="adaptive: smallest macro step [s] (default: step / 1000)")
    p.add_argument("--max-step", dest="max_step", type=float, default=None,
                   help="adaptive: largest macro step [s], at most --step (default: --step)")
    p.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default=None,
                   help="adaptive: the passes of its step doubling (default gauss-seidel; jacobi: "
                        "before, and on a system with an algebraic loop)")


def _add_trust_options(p) -> None:
    from .masters.energy import DEFAULT_TOL
    p.add_argument("--energy-tol", dest="energy_tol", type=float, default=DEFAULT_TOL,
                   help="warn when a power bond's energy residual exceeds this fraction of the energy "
                        f"transferred (default {DEFAULT_TOL:g})")
    p.add_argument("--strict", action="store_true",
                   help="a component's plausibility warning stops the run, an energy residual above "
                        "--energy-tol fails it after the run: exit code 3 either way")


def _add_system_options(p) -> None:
    """What simulate and sweep share: the system and its run settings (None: the system's)."""
    p.add_argument("system", help="an SSP archive, or the name of one of our systems (its built archive)")
    p.add_argument("--stop", type=float, default=None, help="stop time [s] (default: the system's)")
    p.add_argument("--step", type=float, default=None, help="communication step [s] (default: the system's)")
    p.add_argument("--master", choices=MASTERS + MODES, default=None,
                   help="co-simulation master (default: the system's, printed in the first line)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hydroleg", description="hydroleg: FMI co-simulation of hydraulic legged-robot actuators")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the experiments (the systems: hydroleg systems)").set_defaults(fn=cmd_list)
    _add_discovery(sub)
    sub.add_parser("build", help="build every FMU and SSP archive into the build folder "
                   "($HYDROLEG_BUILD; build/ in a checkout; else ~/.cache/hydroleg/VERSION)").set_defaults(fn=cmd_build)
    r = sub.add_parser("run", help="run an experiment (or all)")
    r.add_argument("name")
    r.add_argument("--out", default="out")
    r.add_argument("--master", choices=MASTERS + MODES, default=None,
                   help="co-simulation master (default: the experiment's own, see README)")
    r.add_argument("--step", type=float, default=None,
                   help="communication step [s] (default: the experiment's own, see README)")
    r.add_argument("--fmus", choices=BUILDS, default="pythonfmu",
                   help="which build of the FMUs the systems use (default pythonfmu; native: plain C FMI 2.0, "
                        "build/native/ssp; native-fmi3: the same as FMI 3.0, build/native/ssp-fmi3)")
    r.add_argument("--full", action="store_true", help="the sweep studies (sweep-*) at their full size, for a cluster")
    r.add_argument("--scheduler", default=None,
                   help="tcp://HOST:PORT: the sweep studies run on this dask cluster (default: a LocalCluster)")
    _add_tolerance_options(r)
    r.set_defaults(fn=cmd_run)
    s = sub.add_parser("simulate", help="run any SSP archive")
    _add_system_options(s)
    s.add_argument("--out", default=None, help="CSV file for the recorded connectors")
    s.add_argument("--param", action="append", help="component.variable=value (after the SSP's bindings)")
    s.add_argument("--fmus", choices=BUILDS, default="pythonfmu",
                   help="with a system name: which build's archive (default pythonfmu)")
    s.add_argument("--multiplier", action="append",
                   help="component=N for --master multirate (overrides the SSD's org.hydroleg.multirate annotation)")
    s.add_argument("--metric", action="append", help="a study metric, printed and in X.json (repeatable): "
                   "step:SIGNAL@T_STEP=REF[,band=B][,from=Y0], track:SIGNAL~REFERENCE, sine:SIGNAL~REFERENCE@FREQ_HZ")
    _add_tolerance_options(s)
    _add_trust_options(s)
    s.set_defaults(fn=cmd_simulate)
    w = sub.add_parser("sweep", help="parameter sweep / Monte Carlo of an SSP archive on dask (docs/sweeps.md)")
    _add_system_options(w)
    w.add_argument("--vary", action="append", help="component.variable=v1,v2,... (repeatable: the grid is the product)")
    w.add_argument("--sample", action="append", help="component.variable=lo:hi (Latin hypercube; with --samples)")
    w.add_argument("--samples", type=int, default=0, help="number of Latin hypercube points")
    w.add_argument("--oat", action="append", help="component.variable=lo:hi or lo:base:hi (repeatable): one at a "
                   "time around the bases, a tornado chart; not with --vary / --sample")
    w.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube (default 0)")
    w.add_argument("--output", nargs="+", required=True, help="connectors (final, min, max, mean, rms per case) or "
                   "study metrics: step:SIGNAL@T_STEP=REF[,band=B][,from=Y0], track:SIGNAL~REFERENCE, "
                   "sine:SIGNAL~REFERENCE@FREQ_HZ (docs/sweeps.md)")
    w.add_argument("--reference", default=None, help="a CSV (time, connectors...; as `hydroleg simulate` writes): "
                   "each output it holds gets <output>.nrmse_pct against it")
    w.add_argument("--chunk", type=int, default=None, help="cases per dask task (default: about 8 tasks per worker)")
    w.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    w.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of an existing dask.distributed cluster")
    w.add_argument("--out", default="out/sweep", help="folder for cases.parquet, cases.csv, summary.json, plots")
    w.add_argument("--resume", action="store_true", help="skip the cases already in --out")
    w.add_argument("--fmus", choices=BUILDS, default="pythonfmu",
                   help="with a system name: which build's archive (default pythonfmu)")
    _add_tolerance_options(w)
    w.set_defaults(fn=cmd_sweep)
    rp = sub.add_parser("report", help="write DIR/index.html (the report) and DIR/summary.md from a run's output folder")
    rp.add_argument("dir", metavar="DIR", help="an output folder of `hydroleg run` (DIR/NAME/summary.json)")
    rp.set_defaults(fn=cmd_report)
    b = sub.add_parser("bench", help="benchmarks; writes OUT/bench.json")
    b.add_argument("--out", default="out")
    b.set_defaults(fn=cmd_bench)
    k = sub.add_parser("soak", help="one long run with memory watched; writes OUT/soak.json")
    k.add_argument("--system", default="hdu-step")
    k.add_argument("--minutes", type=float, default=60.0, help="simulated minutes")
    k.add_argument("--step", type=float, default=1e-3,
                   help="communication step [s] (leg-position: 2.5e-4, the step its lines are sized for)")
    k.add_argument("--out", default="out")
    k.set_defaults(fn=cmd_soak)
    args = ap.parse_args(argv)
    return args.fn(args)


def entry() -> None:
    """Console-script entry.  The process exits normally, exit handlers and all: the FMU
    libraries' teardown is safe (fmus/shim/fmi2_shim.c, docs/architecture.md "Ownership
    and teardown")."""
    sys.exit(main())


if __name__ == "__main__":
    entry()
