"""Pure-Python (numpy) ports of C cores: an independent check of the C code and the
baseline of the C-vs-Python benchmark. Not used inside the FMUs."""
