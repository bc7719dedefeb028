"""The campaign file: what to run, how to vary it, and what every run must achieve.

A campaign is a TOML file::

    name = "robot3d_uncertain"      # default: the file's stem
    seed = 1                        # sampling seed: run i's values depend on (seed, i) only
    runs = 20                       # samples (per grid point, when there are grid parameters)

    [target]
    scenario = "robot3d"            # a shipped scenario or a scenario TOML file, or:
    # ssp = "ssp/robot3d.ssp"       # an SSP (then keys below are FMU variables "plant.m[1]")
    variants = []                   # scenario variants (ssp: parameter_set = "nominal")
    backend = "fmu"                 # "fmu" (default: the FMUs, one process per run) or "monolithic"
    stop_time = 60.0                # optional: shorter than the scenario's experiment
    step_size = 0.005               # optional
    keep_nominal_model = true       # the controller keeps the nominal model when plant.params vary
    timeout = 600.0                 # s per run (the run is recorded as an error past it)

    [overrides]                     # fixed for every run
    "plant.disturbance.start" = 25.0

    [parameters]                    # varied: one distribution per key
    "plant.params.m" = { dist = "uniform", rel = 0.5 }        # nominal × U(0.5, 1.5), per element
    "plant.params.k" = { dist = "loguniform", factor = [0.5, 2.0] }
    "plant.noise.seed" = { dist = "index", offset = 100 }     # 100 + run index
    "plant.disturbance.magnitude" = { dist = "uniform", low = 2.0, high = 8.0 }
    "controller.Lambda" = { grid = [1.0, 2.0] }               # full factorial over grid keys

    [metrics]                       # metric windows (default: the scenario's experiment table)
    t_transient = 20.0
    t_recover = 20.0

    [[criteria]]
    name = "tracking after the transient"
    metric = "rms_e"                # a field of softfmu.sim.metrics.Metrics, or pi_hat_rel
    max = 0.08                      # or min = …, equals = false, max_vs_nominal = 2.0 (× the
                                    # nominal run's value: the target without varied values)
    fraction = 1.0                  # share of the runs that must pass (default: all)

    [store]
    max_samples = 1000              # time series kept per run (decimated), float32
    signals = "all"                 # or a list of "component.variable" names

Distributions (``dist``): ``uniform`` (``low``/``high``, or ``rel`` = r for nominal × U(1−r,
1+r), or ``factor = [a, b]`` for nominal × U(a, b)), ``loguniform`` (``low``/``high`` or
``factor``), ``normal`` (``mean``/``std`` or ``rel_std``: nominal × N(1, s²)), ``integers``
(``low``..``high`` inclusive), ``choice`` (``values``), ``index`` (``offset`` + run index: a
distinct noise seed per run), ``grid`` (``values``, or the short form ``{ grid = [...] }``).
Relative forms scale the nominal value: the scenario's (after variants and overrides;
``plant.params.*`` broadcast to one value per segment or coordinate) or, for an SSP, the
parameter set's or the FMU's start value.  ``per_element = false`` draws one factor for all
elements of a vector (default: each element independently).  ``grid`` keys form a full
factorial; there are ``runs`` samples per grid point, run i being grid point i mod n_grid.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..cliutil import read_toml
from ..errors import ParameterError, unknown_name

BACKENDS = ("fmu", "native", "monolithic", "ssp")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice", "index", "grid")
#: softfmu.sim.metrics.Metrics, plus pi_hat_rel = pi_hat_max / ‖π(true plant)‖ (scenario targets)
METRICS = ("rms_e", "rms_e_dist", "e_dist_peak", "pi_hat_max", "pi_hat_rel", "tau_peak", "diverged")
_TOP_KEYS = {"name", "description", "seed", "runs", "target", "overrides", "parameters", "metrics"}
_TOP_KEYS |= {"criteria", "store"}
_TARGET_KEYS = {"scenario", "ssp", "variants", "parameter_set", "backend", "stop_time", "step_size"}
_TARGET_KEYS |= {"algorithm", "keep_nominal_model", "timeout", "retries"}


def _fail(where: str, msg: str) -> ParameterError:
    return ParameterError(f"{where}: {msg}")


@dataclass(frozen=True)
class Distribution:
    """One varied key: ``kind`` one of :data:`DISTRIBUTIONS`, its arguments in ``args``."""

    key: str
    kind: str
    args: dict[str, Any]
    per_element: bool = True

    @classmethod
    def parse(cls, key: str, spec: Any, where: str) -> Distribution:
        if not isinstance(spec, dict):
            raise _fail(where, f'Parameter {key!r} needs a table like {{ dist = "uniform", rel = 0.5 }}.')
        spec = dict(spec)
        if "grid" in spec:
            spec = {"dist": "grid", "values": spec.pop("grid"), **spec}
        kind = spec.pop("dist", None)
        if kind not in DISTRIBUTIONS:
            raise _fail(where, f"Parameter {key!r}: dist must be one of {DISTRIBUTIONS}, got {kind!r}.")
        per_element = spec.pop("per_element", True)
        if not isinstance(per_element, bool):
            raise _fail(where, f"Parameter {key!r}: per_element must be true or false.")
        d = cls(key, kind, spec, per_element)
        d._check(where)
        return d

    def _check(self, where: str) -> None:
        a, k = self.args, self.kind
        w = f"{where}: parameter {self.key!r} ({k})"
        all_forms: dict[str, list[tuple[str, ...]]] = {
            "uniform": [("low", "high"), ("rel",), ("factor",)],
            "loguniform": [("low", "high"), ("factor",)],
            "normal": [("mean", "std"), ("rel_std",)],
            "integers": [("low", "high")],
            "choice": [("values",)],
            "index": [(), ("offset",)],
            "grid": [("values",)],
        }
        forms = all_forms[k]
        if set(a) not in [set(f) for f in forms]:
            raise ParameterError(
                f"{w}: Arguments must be one of {[list(f) for f in forms]}, got {sorted(a)}."
            )
        for name in ("low", "high", "rel", "mean", "std", "rel_std", "offset"):
            if name in a and not (isinstance(a[name], int | float) and math.isfinite(a[name])):
                raise ParameterError(f"{w}: {name} must be a finite number, got {a[name]!r}.")
        if "factor" in a:
            f = a["factor"]
            if not (isinstance(f, list) and len(f) == 2 and all(isinstance(x, int | float) for x in f)):
                raise ParameterError(f"{w}: Factor must be [low, high], got {f!r}.")
            if not f[0] <= f[1]:
                raise ParameterError(f"{w}: Factor must have low <= high, got {f!r}.")
        if "low" in a and not a["low"] <= a["high"]:
            raise ParameterError(f"{w}: Needs low <= high, got {a['low']!r} > {a['high']!r}.")
        if k == "loguniform" and min(a.get("factor", [a.get("low", 1.0)])) <= 0:
            raise ParameterError(f"{w}: Bounds must be > 0.")
        if k == "loguniform" and "low" in a and a["low"] <= 0:
            raise ParameterError(f"{w}: Bounds must be > 0.")
        if "rel" in a and not 0 <= a["rel"] < 1:
            raise ParameterError(f"{w}: The relative spread rel must be in [0, 1), got {a['rel']!r}.")
        if "std" in a and a["std"] < 0 or "rel_std" in a and a["rel_std"] < 0:
            raise ParameterError(f"{w}: The standard deviation must be >= 0.")
        if k == "integers" and not all(isinstance(a[n], int) for n in ("low", "high")):
            raise ParameterError(f"{w}: Low and high must be integers.")
        if k in ("choice", "grid") and not (isinstance(a["values"], list) and a["values"]):
            raise ParameterError(f"{w}: Values must be a non-empty list.")

    @property
    def relative(self) -> bool:
        """Whether the draw scales the nominal value."""
        return any(n in self.args for n in ("rel", "factor", "rel_std"))

    def sample(self, rng: np.random.Generator, nominal: Any, run_index: int, grid_value: Any = None) -> Any:
        """One value: a float, int, list of floats (a vector key) or a ``values`` entry."""
        a, k = self.args, self.kind
        if k == "grid":
            return grid_value
        if k == "index":
            return int(a.get("offset", 0)) + run_index
        if k == "choice":
            return a["values"][int(rng.integers(len(a["values"])))]
        if k == "integers":
            return int(rng.integers(a["low"], a["high"], endpoint=True))
        nom = None if nominal is None else np.asarray(nominal, dtype=float)
        if self.relative and nom is None:
            raise ParameterError(f"Parameter {self.key!r}: a relative distribution needs a nominal value.")
        shape = nom.shape if (nom is not None and self.per_element) else ()
        if k == "uniform":
            if "low" in a:
                x = rng.uniform(a["low"], a["high"], shape)
            else:
                lo, hi = (1 - a["rel"], 1 + a["rel"]) if "rel" in a else a["factor"]
                x = rng.uniform(lo, hi, shape)
        elif k == "loguniform":
            lo, hi = (a["low"], a["high"]) if "low" in a else a["factor"]
            x = np.exp(rng.uniform(math.log(lo), math.log(hi), shape))
        else:  # normal
            x = (
                rng.normal(a["mean"], a["std"], shape)
                if "mean" in a
                else rng.normal(1.0, a["rel_std"], shape)
            )
        if self.relative and nom is not None:
            x = nom * x
        x = np.asarray(x, dtype=float)
        if nom is not None and nom.ndim and (self.relative or self.per_element):
            return np.broadcast_to(x, nom.shape).tolist()
        return float(x) if x.ndim == 0 else x.tolist()


@dataclass(frozen=True)
class Criterion:
    """metric ≤ max, ≥ min, == equals, or ≤ max_vs_nominal × (the nominal run's metric), for at
    least ``fraction`` of the runs.  The nominal run is the target without the varied values
    (run index −1, run by every campaign), so a relative bound follows the scenario's numbers."""

    name: str
    metric: str
    op: str
    value: float | bool
    fraction: float = 1.0

    @classmethod
    def parse(cls, spec: Any, where: str) -> Criterion:
        if not isinstance(spec, dict):
            raise _fail(where, "Each [[criteria]] entry must be a table.")
        spec = dict(spec)
        metric = spec.pop("metric", None)
        if metric not in METRICS:
            raise _fail(where, f"Criterion metric must be one of {METRICS}, got {metric!r}.")
        ops = [k for k in ("max", "min", "equals", "max_vs_nominal") if k in spec]
        if len(ops) != 1:
            raise _fail(
                where, f"Criterion on {metric!r} needs exactly one of max, min, equals, max_vs_nominal."
            )
        op = ops[0]
        value = spec.pop(op)
        if metric == "diverged" and (op != "equals" or not isinstance(value, bool)):
            raise _fail(where, "Criterion on 'diverged' must be equals = true or false.")
        if metric != "diverged" and not (isinstance(value, int | float) and not isinstance(value, bool)):
            raise _fail(where, f"Criterion on {metric!r}: {op} must be a number, got {value!r}.")
        if op == "max_vs_nominal" and not value > 0:
            raise _fail(where, f"Criterion on {metric!r}: max_vs_nominal must be > 0, got {value!r}.")
        fraction = spec.pop("fraction", 1.0)
        if not (isinstance(fraction, int | float) and 0 < fraction <= 1):
            raise _fail(where, f"Criterion on {metric!r}: fraction must be in (0, 1], got {fraction!r}.")
        name = spec.pop("name", "")
        if spec:
            raise _fail(where, f"Criterion on {metric!r}: unknown keys {sorted(spec)}.")
        c = cls(str(name), metric, op, value, float(fraction))
        return c if name else cls(c.text(), metric, op, value, float(fraction))

    def bound(self, nominal: dict[str, Any] | None = None) -> float | bool | None:
        """The threshold (None: relative to a nominal run that has no finite value)."""
        if self.op != "max_vs_nominal":
            return self.value
        v = (nominal or {}).get(self.metric)
        if not isinstance(v, int | float) or not math.isfinite(v):
            return None
        return float(self.value) * float(v)

    def text(self, nominal: dict[str, Any] | None = None) -> str:
        share = "" if self.fraction == 1 else f" in ≥ {self.fraction:.0%} of the runs"
        if self.op == "max_vs_nominal":
            b = self.bound(nominal)
            at = f" = {b:.4g}" if isinstance(b, float) else ""
            return f"{self.metric} ≤ {self.value:g} × nominal{at}{share}"
        sym = {"max": "≤", "min": "≥", "equals": "="}[self.op]
        val = str(self.value).lower() if isinstance(self.value, bool) else f"{self.value:g}"
        return f"{self.metric} {sym} {val}{share}"

    def check(self, metrics: dict[str, Any] | None, nominal: dict[str, Any] | None = None) -> bool:
        """Whether one run's metrics pass (a run without metrics fails every criterion)."""
        if not metrics or self.metric not in metrics:
            return False
        v = metrics[self.metric]
        if self.op == "equals":
            return bool(v) == self.value
        b = self.bound(nominal)
        if v is None or b is None or not math.isfinite(float(v)):
            return False
        return float(v) >= float(b) if self.op == "min" else float(v) <= float(b)


@dataclass(frozen=True)
class Target:
    """What one run simulates."""

    scenario: str | None = None
    ssp: str | None = None
    variants: tuple[str, ...] = ()
    parameter_set: str | None = None
    backend: str = "fmu"
    stop_time: float | None = None
    step_size: float | None = None
    algorithm: str = "jacobi"
    keep_nominal_model: bool = True
    timeout: float = 3600.0
    retries: int = 1


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    target: Target
    seed: int = 0
    runs: int = 1
    description: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    parameters: tuple[Distribution, ...] = ()
    criteria: tuple[Criterion, ...] = ()
    windows: dict[str, float] = field(default_factory=dict)
    max_samples: int = 1000
    signals: tuple[str, ...] | None = None  # None: all
    path: str | None = None

    @property
    def grid(self) -> tuple[Distribution, ...]:
        return tuple(d for d in self.parameters if d.kind == "grid")

    @property
    def n_grid(self) -> int:
        return int(np.prod([len(d.args["values"]) for d in self.grid])) if self.grid else 1

    @property
    def n_runs(self) -> int:
        return self.runs * self.n_grid

    def grid_point(self, run_index: int) -> dict[str, Any]:
        """The grid values of run i (mixed radix of i mod n_grid, the first grid key fastest)."""
        j = run_index % self.n_grid
        out = {}
        for d in self.grid:
            vals = d.args["values"]
            out[d.key] = vals[j % len(vals)]
            j //= len(vals)
        return out

    def rng(self, run_index: int, key: str) -> np.random.Generator:
        """The generator of one key in one run: a function of (seed, run index, key) only, so
        adding, removing or reordering other keys or runs changes nothing else."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(run_index, zlib.crc32(key.encode())))
        return np.random.Generator(np.random.PCG64(ss))

    def with_runs(self, runs: int) -> CampaignSpec:
        from dataclasses import replace

        return replace(self, runs=int(runs))

    def definition(self) -> dict[str, Any]:
        """Everything that decides a run's result (not ``runs``, criteria or storage): the
        fingerprint of a campaign folder."""
        t = self.target
        return {
            "target": {
                "scenario": t.scenario,
                "ssp": t.ssp,
                "variants": list(t.variants),
                "parameter_set": t.parameter_set,
                "backend": t.backend,
                "stop_time": t.stop_time,
                "step_size": t.step_size,
                "algorithm": t.algorithm,
                "keep_nominal_model": t.keep_nominal_model,
            },
            "seed": self.seed,
            "overrides": self.overrides,
            "parameters": [[d.key, d.kind, d.args, d.per_element] for d in self.parameters],
            "windows": self.windows,
            "max_samples": self.max_samples,
            "signals": list(self.signals) if self.signals is not None else None,
            "target_digest": self.target_digest,
        }

    @functools.cached_property
    def target_digest(self) -> str:
        """Hash of what the target reads: the scenario's data with its variants applied, or the
        SSP's files — so a folder of runs made before the scenario data (say, a tolerance) or
        the system changed is not silently continued.  (A change of softfmu's code is not part
        of it: the engine warns when runs are resumed on other code, ``--restart`` starts
        over.)  Computed once per spec: the fingerprint, the stored definition and the report
        read it."""
        h = hashlib.sha256()
        t = self.target
        if t.scenario is not None:
            from ..scenarios import load as load_scenario

            data = load_scenario(t.scenario, list(t.variants)).data
            h.update(json.dumps(data, sort_keys=True, default=str).encode())
        elif t.ssp is not None:
            path = Path(t.ssp)
            files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
            for f in files:
                if f.is_file():
                    h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode())
                    h.update(f.read_bytes())
        return h.hexdigest()[:16]

    def fingerprint(self) -> str:
        blob = json.dumps(self.definition(), sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def parse(data: dict[str, Any], name: str = "campaign", path: str | None = None) -> CampaignSpec:
    """A :class:`CampaignSpec` from the file's tables (see the module docstring)."""
    where = f"campaign {path or name!r}"
    for key in sorted(set(data) - _TOP_KEYS):
        raise _fail(where, unknown_name("top-level key", key, _TOP_KEYS))
    tgt = data.get("target")
    if not isinstance(tgt, dict):
        raise _fail(where, 'Missing table [target] (scenario = "…" or ssp = "…").')
    for key in sorted(set(tgt) - _TARGET_KEYS):
        raise _fail(where, unknown_name("key", key, _TARGET_KEYS, "[target]"))
    if ("scenario" in tgt) == ("ssp" in tgt):
        raise _fail(where, "[target] needs exactly one of scenario or ssp.")
    backend = tgt.get("backend", "ssp" if "ssp" in tgt else "fmu")
    if backend not in BACKENDS:
        raise _fail(where, f"[target] backend must be one of {BACKENDS}, got {backend!r}.")
    if "ssp" in tgt and backend != "ssp":
        raise _fail(where, 'An SSP target runs with backend = "ssp".')
    if "scenario" in tgt and backend == "ssp":
        raise _fail(
            where, 'Backend "ssp" needs an ssp target; a scenario runs with "fmu", "native" or "monolithic".'
        )
    variants = tgt.get("variants", [])
    if not (isinstance(variants, list) and all(isinstance(v, str) for v in variants)):
        raise _fail(where, "[target] variants must be a list of names.")
    for key in ("stop_time", "step_size", "timeout"):
        v = tgt.get(key)
        if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise _fail(where, f"[target] {key} must be > 0 s, got {v!r}.")
    base = Path(path).parent if path else Path.cwd()

    def resolve(p: str) -> str:
        q = Path(p)
        if not q.is_absolute() and (q.suffix or "/" in p):
            cand = base / q
            if cand.exists() or not q.exists():
                return str(cand.resolve())
        return p

    target = Target(
        scenario=resolve(tgt["scenario"]) if "scenario" in tgt else None,
        ssp=resolve(tgt["ssp"]) if "ssp" in tgt else None,
        variants=tuple(variants),
        parameter_set=tgt.get("parameter_set"),
        backend=backend,
        stop_time=float(tgt["stop_time"]) if "stop_time" in tgt else None,
        step_size=float(tgt["step_size"]) if "step_size" in tgt else None,
        algorithm=str(tgt.get("algorithm", "jacobi")),
        keep_nominal_model=bool(tgt.get("keep_nominal_model", True)),
        timeout=float(tgt.get("timeout", 3600.0)),
        retries=int(tgt.get("retries", 1)),
    )
    seed, runs = data.get("seed", 0), data.get("runs", 1)
    if not (isinstance(seed, int) and seed >= 0):
        raise _fail(where, f"Seed must be a non-negative integer, got {seed!r}.")
    if not (isinstance(runs, int) and runs >= 1):
        raise _fail(where, f"Runs must be a positive integer, got {runs!r}.")
    params = data.get("parameters", {})
    overrides = data.get("overrides", {})
    if not isinstance(params, dict) or not isinstance(overrides, dict):
        raise _fail(where, "[parameters] and [overrides] must be tables of dotted keys.")
    both = sorted(set(params) & set(overrides))
    if both:
        raise _fail(where, f"Keys both varied and fixed: {both}.")
    dists = tuple(Distribution.parse(k, v, where) for k, v in params.items())
    crit = data.get("criteria", [])
    if not isinstance(crit, list):
        raise _fail(where, "Criteria must be an array of tables ([[criteria]]).")
    windows = data.get("metrics", {})
    for key in sorted(set(windows) - {"t_transient", "t_recover", "t_dist"}):
        raise _fail(where, unknown_name("key", key, ("t_transient", "t_recover", "t_dist"), "[metrics]"))
    store = data.get("store", {})
    max_samples = store.get("max_samples", 1000)
    if not (isinstance(max_samples, int) and max_samples >= 2):
        raise _fail(where, f"[store] max_samples must be an integer >= 2, got {max_samples!r}.")
    signals = store.get("signals", "all")
    if signals != "all" and not (isinstance(signals, list) and all(isinstance(s, str) for s in signals)):
        raise _fail(where, '[store] signals must be "all" or a list of "component.variable" names.')
    return CampaignSpec(
        name=str(data.get("name", name)),
        target=target,
        seed=seed,
        runs=runs,
        description=str(data.get("description", "")),
        overrides=dict(overrides),
        parameters=dists,
        criteria=tuple(Criterion.parse(c, where) for c in crit),
        windows={k: float(v) for k, v in windows.items()},
        max_samples=max_samples,
        signals=None if signals == "all" else tuple(signals),
        path=path,
    )


def load(path: str | Path) -> CampaignSpec:
    """Read and check a campaign file."""
    p = Path(path)
    return parse(read_toml(p, "campaign file"), p.stem, str(p.resolve()))
