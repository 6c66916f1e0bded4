"""Controllers: objects mapping the measurement vector m[k] (see railmpc_core.measurement) to forces."""
