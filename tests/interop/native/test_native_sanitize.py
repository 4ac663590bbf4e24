"""Issue 32: every native FMU rebuilt with AddressSanitizer + UBSan, driven by random FMI call sequences.

Each model's FMI 2 FMU is rebuilt from its own sources/ with its own Makefile (CFLAGS
overridden: -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer
-fno-sanitize-recover=all), and fuzz_host.c (next to this file, built with the same flags)
runs seeded random call sequences on it: legal life cycles, calls in the wrong state,
hostile values (inf, nan, 1e300, subnormal, negative steps, huge times), FMU states taken,
restored in a second instance (which must continue bit for bit), serialized and altered
(a flipped bit, truncated, another model's state: each must be refused), Reset, Terminate,
and FreeInstance with states left unfreed (LeakSanitizer: FreeInstance frees them).

Failure: any sanitizer report (halt_on_error=1: the process fails), a leak, a failed check
of the host, or a hang: every FMI call runs under alarm(CALL_TIMEOUT_S = 20 s) in the host
and the whole run under the subprocess timeout.  Bounded: SEQ_BUDGET s of sequences per
model (at most MAX_SEQ), 17 models, builds two at a time: about 2-3 minutes on 2 cores.
The seed is fixed (SEED + the model's index), so a failure reproduces with the command
line printed.  The count of sequences per model is printed and written to
build/sanitize/sequences.json.
"""
import json
import os
import shutil
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from fmpy import read_model_description

import native_helpers as nh
from hydroleg.fmus import build

SEED = 32
SEQ_BUDGET = 5.0          # s of random sequences per model
MAX_SEQ = 5000
SAN = "-O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all"
CFLAGS = f"{SAN} -std=c99 -fPIC -shared -fno-fast-math -D_POSIX_C_SOURCE=200809L"
ENV = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=1",
       "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
OUT = build.BUILD / "sanitize"


def _sanitizers_work(tmp: Path) -> str:
    """'' when gcc builds and runs an ASan + UBSan program here, else why not."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return "no C compiler"
    src = tmp / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    r = subprocess.run([cc, *SAN.split(), str(src), "-o", str(tmp / "probe")], capture_output=True, text=True)
    if r.returncode:
        return f"{cc} cannot build with -fsanitize=address,undefined: {r.stderr[-300:]}"
    r = subprocess.run([str(tmp / "probe")], capture_output=True, text=True, env={**os.environ, **ENV})
    return "" if r.returncode == 0 else f"an ASan program does not run here: {r.stderr[-300:]}"


def spec(md) -> str:
    """The host's variable list: parameters with their start values, inputs, Real outputs."""
    lines = []
    for v in md.modelVariables:
        t = {"Real": "R", "Integer": "I", "Boolean": "B"}.get(v.type)
        if not t:
            continue
        if v.causality == "parameter":
            start = {"true": 1.0, "false": 0.0}.get(str(v.start).lower(), v.start)
            lines.append(f"P {v.valueReference} {t} {float(start)!r}")
        elif v.causality == "input":
            lines.append(f"U {v.valueReference} {float(v.start)!r}")
        elif v.causality == "output":
            lines.append(f"Y {v.valueReference} {t}")
    return "\n".join(lines) + "\n"


def build_asan(model: str, folder: Path) -> tuple[Path, str, Path]:
    """The model's FMI 2 FMU rebuilt from its sources/ with the sanitizers: (binary, guid, spec)."""
    fmu = nh.native_fmu(model, 2)
    d = nh.unpack(fmu, folder / model)
    md = read_model_description(str(fmu))
    out = f"{model}_asan.so"
    r = subprocess.run(["make", "-s", f"CFLAGS={CFLAGS}", f"OUT={out}"], cwd=d / "sources",
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (d / "spec").write_text(spec(md))
    return d / "sources" / out, md.guid, d / "spec"


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sanitize")
    why = _sanitizers_work(tmp)
    if why:
        pytest.skip(why)
    nh.ensure_native_fmus()
    host = tmp / "fuzz_host"
    r = subprocess.run(["gcc", *SAN.split(), "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{nh.fmpy_include()}",
                        str(nh.HERE / "fuzz_host.c"), "-o", str(host), "-ldl", "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with ThreadPoolExecutor(max_workers=2) as pool:
        builds = dict(zip(nh.MODELS, pool.map(lambda m: build_asan(m, tmp), nh.MODELS)))
    return host, builds, tmp


def test_random_fmi_call_sequences_under_asan_and_ubsan(sanitized):
    host, builds, tmp = sanitized
    counts, failures, foreign = {}, [], ""
    t_all = time.perf_counter()
    for i, model in enumerate(nh.MODELS):
        binary, guid, spec_file = builds[model]
        dump = tmp / f"{model}.state"
        cmd = [str(host), str(binary), guid, str(spec_file), str(SEED + i), str(MAX_SEQ), str(SEQ_BUDGET),
               foreign, str(dump)]
        t0 = time.perf_counter()
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **ENV},
                               timeout=SEQ_BUDGET + 120)
        except subprocess.TimeoutExpired:
            failures.append(f"{model}: the host did not finish (hang): {' '.join(cmd)}")
            continue
        line = next((x for x in r.stdout.splitlines() if x.startswith("SEQUENCES")), "")
        counts[model] = {"seed": SEED + i, "wall_s": round(time.perf_counter() - t0, 2),
                         **dict(zip(line.split()[::2], map(int, line.split()[1::2])))}
        print(f"{model}: {line} ({counts[model]['wall_s']} s)")
        if r.returncode != 0:
            failures.append(f"{model}: exit {r.returncode}: {' '.join(cmd)}\n{r.stderr[-4000:]}")
        if dump.exists():
            foreign = str(dump)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "sequences.json").write_text(json.dumps(
        {"total_wall_s": round(time.perf_counter() - t_all, 1), "models": counts}, indent=1))
    assert not failures, "\n\n".join(failures)
    assert all(c.get("SEQUENCES", 0) > 0 and c.get("STEPS_OK", 0) > 0 for c in counts.values()), counts
