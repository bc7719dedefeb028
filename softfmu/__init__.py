"""softfmu: soft-robot models and adaptive control as FMI 2.0 co-simulation components."""

__version__ = "0.1.0"
