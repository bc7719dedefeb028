"""softfmu as FMI 2.0 co-simulation FMUs: specifications (``spec``), the builder (``build``),
the pythonfmu slaves they run (``slave``) and the environment for C hosts (``env``).

Importing this package imports none of them (the FMUs bundle it)."""
