"""The component library: one folder per component (its C core, parameter table and README); data for the builders in hydroleg.fmus."""
