"""Tableau of the explicit Runge–Kutta pair DOPRI5 (Dormand & Prince 1980), with its continuous
extension (Hairer, Nørsett & Wanner, *Solving ODEs I*, II.6 and the code DOPRI5).

Seven stages (the seventh is f at the new state, so a step needs six new evaluations of f after
the first one), order 5, embedded order 4, a continuous extension of order 4:

    k_i = f(y + h Σ_j a_ij k_j),   y_new = y + h Σ b_i k_i,   y_err = h Σ (b_i − b̂_i) k_i
    y(t + θh) = y + θ (r₁ + (1 − θ)(r₂ + θ (r₃ + (1 − θ) r₄)))

with r₁ = y_new − y, r₂ = h k₁ − r₁, r₃ = r₁ − h k₇ − r₂ and r₄ = h Σ d_i k_i.  The method is
for the non-stiff models (rod inertia, no near-massless modes); its stiffness test (DOPRI5's)
is h ρ with ρ = ‖k₇ − k₆‖ / ‖y_new − y₆‖ (stages 6 and 7 both sit at t + h), an estimate of
the dominant eigenvalue: beyond 3.25 the step size is set by stability, not by accuracy.
"""

from __future__ import annotations

ORDER = 5
EMBEDDED_ORDER = 4

A: tuple[tuple[float, ...], ...] = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
C: tuple[float, ...] = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
B: tuple[float, ...] = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
E: tuple[float, ...] = (
    71 / 57600,
    0.0,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)
D: tuple[float, ...] = (
    -12715105075 / 11282082432,
    0.0,
    87487479700 / 32700410799,
    -10690763975 / 1880347072,
    701980252875 / 199316789632,
    -1453857185 / 822651844,
    69997945 / 29380423,
)
#: DOPRI5's stiffness test: h ρ beyond this on 15 accepted steps (without 6 below it between)
STIFF_BOUND = 3.25
STIFF_COUNT = 15
NONSTIFF_RESET = 6
