"""Symbolic model definitions (CasADi): the single source of every model's maths.

Nothing here is imported on the hot path: the runtime (``softfmu.runtime``) loads
functions built from these expressions, compiled to C or evaluated by CasADi's VM.
"""
