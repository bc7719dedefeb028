"""Simulation building blocks shared by the library's closed loop and the FMUs."""
