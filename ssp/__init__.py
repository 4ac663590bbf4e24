"""SSP co-simulation orchestration."""
