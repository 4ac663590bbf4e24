"""All experiments: name -> function(out_dir, master=..., step=...) -> Outcome."""
from . import hdu, leg, leg_accuracy

EXPERIMENTS = {**hdu.EXPERIMENTS, **leg.EXPERIMENTS, **leg_accuracy.EXPERIMENTS}
DEFAULT_MASTER = {**hdu.DEFAULT_MASTER, **leg.DEFAULT_MASTER, **leg_accuracy.DEFAULT_MASTER}
DEFAULT_STEP = {**{n: 1e-3 for n in hdu.EXPERIMENTS}, **leg.DEFAULT_STEP, **leg_accuracy.DEFAULT_STEP}
