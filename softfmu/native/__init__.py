"""Native FMUs: every softfmu FMU as FMI 2.0 co-simulation in C (no Python at run time)."""
