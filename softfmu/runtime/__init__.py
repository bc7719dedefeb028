"""Numerical runtime: compiled kernels, the stiff integrator, noise.  Imports no CasADi
unless a kernel must be built or the no-compiler fallback is used."""
