"""The paper's scenarios as data (``data/*.toml``) and the code that builds and runs them.

A scenario file has the tables ``plant`` (model, n, params, initial, noise, disturbance,
integrator), ``controller`` (kind, model, gains, nominal), ``reference`` (channels),
``experiment`` (step, stop, scheme, metric windows) and ``variants``: named sets of dotted
overrides (``"controller.Kd" = 0.1``) applied in the order given.  Every choice the paper
leaves open is a value in the file with a ``# choice:`` comment saying why.
"""

from .scenario import Scenario, available, load

__all__ = ["Scenario", "available", "load"]
