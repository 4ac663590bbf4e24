"""All experiments: name -> function(out_dir, master=..., step=...) -> Outcome."""
from . import cosim_accuracy, hdu, leg, leg_accuracy, support

EXPERIMENTS = {**hdu.EXPERIMENTS, **leg.EXPERIMENTS, **leg_accuracy.EXPERIMENTS,
               **cosim_accuracy.EXPERIMENTS, **support.EXPERIMENTS}
DEFAULT_MASTER = {**hdu.DEFAULT_MASTER, **leg.DEFAULT_MASTER, **leg_accuracy.DEFAULT_MASTER,
                  **cosim_accuracy.DEFAULT_MASTER, **support.DEFAULT_MASTER}
DEFAULT_STEP = {**{n: 1e-3 for n in hdu.EXPERIMENTS}, **leg.DEFAULT_STEP, **leg_accuracy.DEFAULT_STEP,
                **cosim_accuracy.DEFAULT_STEP, **support.DEFAULT_STEP}
