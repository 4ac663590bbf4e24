"""What test_valgrind.py runs under valgrind: issue 32 item 3's call sequence on ServoValve
(fmpy's FMU2Slave), the life-cycle calls around which the shim's lease is dropped and
granted again (VariableLoadHDU: states, Reset, Terminate, restores), a pythonfmu system
through `hydroleg simulate` (the C master kernel and the shim's fast path), hdu-step with
the iterative master (FMU states saved and restored in C), then a normal interpreter exit
(the FMU libraries' teardown).

usage: python valgrind_driver.py OUT_DIR"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from hydroleg.fmus import build
from hydroleg.ssp import cli


def item3_sequence(out: Path) -> None:
    """Instantiate, EnterInitializationMode, GetFMUstate, ExitInitializationMode, DoStep x 3,
    SetFMUstate (the state of initialization mode), GetReal of a Boolean parameter, DoStep."""
    path = build.FMU_DIR / "ServoValve.fmu"
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(path, unzipdir=str(out / "sv"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="ServoValve", instanceName="sv")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["u"]], [0.5])
    st = s.getFMUstate()
    s.exitInitializationMode()
    for k in range(3):
        s.doStep(k * 1e-3, 1e-3)
    s.setFMUstate(st)
    s.getReal([vr["spool_exact"]])
    s.doStep(0.0, 1e-3)
    print("item 3:", s.getReal([vr["xv"], vr["qA"]]))
    s.freeFMUstate(st)
    s.terminate()
    s.freeInstance()
    shutil.rmtree(folder)


def lifecycle_paths(out: Path) -> None:
    """The calls around which the lease is dropped or granted again: a state taken in
    initialization mode and one in step mode, Reset and a second initialisation, Terminate and
    a restore after it (pythonfmu's state), errors tolerated (fmpy raises on them)."""
    from fmpy.fmi1 import FMICallException
    path = build.FMU_DIR / "VariableLoadHDU.fmu"
    md = read_model_description(path)
    folder = extract(path, unzipdir=str(out / "hdu"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="VariableLoadHDU", instanceName="hdu")
    s.instantiate()
    states = []
    calls = [lambda: s.setupExperiment(startTime=0.0), s.enterInitializationMode, lambda: states.append(s.getFMUstate()),
             s.exitInitializationMode, lambda: s.doStep(0.0, 1e-3), lambda: states.append(s.getFMUstate()), s.reset,
             lambda: s.setupExperiment(startTime=0.0), s.enterInitializationMode, s.exitInitializationMode,
             lambda: s.doStep(0.0, 1e-3), s.terminate, lambda: s.doStep(1e-3, 1e-3)]
    for call in calls:
        try:
            call()
        except FMICallException:
            pass
    for st in states:          # an init-mode state after Terminate, then a step-mode copy
        for call in (lambda: s.setFMUstate(st), lambda: s.doStep(1e-3, 1e-3), lambda: s.freeFMUstate(st)):
            try:
                call()
            except FMICallException:
                pass
    s.freeInstance()
    shutil.rmtree(folder)


def main(out: Path) -> int:
    item3_sequence(out)
    lifecycle_paths(out)
    rc = cli.main(["simulate", "leg-support-imc", "--stop", "0.001", "--step", "0.00025",
                   "--out", str(out / "imc.csv")])
    rc = rc or cli.main(["simulate", "hdu-step", "--stop", "0.004", "--step", "0.001", "--master", "iterative",
                         "--out", str(out / "hdu.csv")])
    print("driver done", rc)
    return rc


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
