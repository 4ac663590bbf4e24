"""Building hydroleg FMUs: parameter tables, C cores, the shared base slave and the FMI shim."""
