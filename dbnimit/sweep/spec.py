"""Sweep files (``dbnimit sweep SPEC.yaml``): tasks × contexts × methods × settings as one list of items.

A sweep file, read with the project's safe YAML loader (unknown keys are errors)::

    format: dbnimit-sweep
    version: 1
    seed: 0                        # demonstrations, contexts and every item's seed derive from it
    tasks: [pick_and_place, whiteboard]   # shipped tasks with a simulated scene
    contexts: 20                   # random new contexts per task (dbnimit.execution.sample_contexts)
    obstacles: false               # also each task's obstacle variants (column, U-shape, forbidden patch)
    variants: []                   # only variants whose label contains one of these words (empty: all)
    methods: [batch, greedy]
    settings:                      # a grid: every combination of these inference settings (InferenceSettings)
      velocity_sigma: [0.5, 1.0]
    demonstrations: ground_truth   # or perceived (rendered images through ArUco perception)
    simulate: true                 # execute every plan in PyBullet and measure the task's success
    plot: {metric: success, by: [task, method, settings]}

Items come in a fixed order: task, then context/variant, then method, then settings combination.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterable, Sequence

from ..errors import ConfigError

__all__ = ["SweepSpec", "load_spec", "spec_from_dict", "plan_items", "learn_skills", "build", "FORMAT", "VERSION"]

FORMAT = "dbnimit-sweep"
VERSION = 1
def _tasks() -> tuple[str, ...]:
    """The tasks a sweep can run: the shipped tasks with a simulated scene (contexts, success predicates)."""
    from ..execution.contexts import simulated_tasks

    return simulated_tasks()
_KEYS = {"format", "version", "seed", "tasks", "contexts", "obstacles", "variants", "methods", "settings",
         "demonstrations", "simulate", "plot"}


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (see the module docstring for the meaning of each field)."""

    tasks: tuple[str, ...]
    contexts: int
    methods: tuple[str, ...] = ("batch",)
    settings: dict[str, tuple] = field(default_factory=dict)
    seed: int = 0
    obstacles: bool = False
    variants: tuple[str, ...] = ()
    demonstrations: str = "ground_truth"
    simulate: bool = True
    plot_metric: str = ""
    plot_by: tuple[str, ...] = ("task", "variant", "method", "settings")
    source: str = "<dict>"

    def setting_grid(self) -> list[dict[str, Any]]:
        """Every combination of the settings grid, in file order (one empty dict when there is no grid)."""
        names = list(self.settings)
        return [dict(zip(names, combo)) for combo in itertools.product(*(self.settings[n] for n in names))]

    def to_dict(self) -> dict[str, Any]:
        """The spec as a sweep-file mapping (written into results.json)."""
        return {"format": FORMAT, "version": VERSION, "seed": self.seed, "tasks": list(self.tasks),
                "contexts": self.contexts, "obstacles": self.obstacles, "variants": list(self.variants),
                "methods": list(self.methods), "settings": {k: list(v) for k, v in self.settings.items()},
                "demonstrations": self.demonstrations, "simulate": self.simulate,
                "plot": {"metric": self.plot_metric, "by": list(self.plot_by)}}


def _list(value: Any, where: str, kind: type, allowed: tuple | None = None) -> tuple:
    items = value if isinstance(value, list) else [value]
    if not items:
        raise ConfigError(f"{where}: expected at least one value")
    for v in items:
        if not isinstance(v, kind) or isinstance(v, bool) and kind is not bool:
            raise ConfigError(f"{where}: expected {kind.__name__} values, got {v!r}")
        if allowed is not None and v not in allowed:
            raise ConfigError(f"{where}: expected some of {', '.join(allowed)}, got {v!r}")
    return tuple(items)


def spec_from_dict(d: Any, source: str = "<dict>") -> SweepSpec:
    """Validate a sweep-file mapping; every problem is a ConfigError naming ``source`` and the key."""
    from ..inference.settings import InferenceSettings
    from ..reproduction import METHODS

    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected a mapping of sweep keys, got {type(d).__name__}")
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {unknown}; expected some of {sorted(_KEYS)}")
    if d.get("format", FORMAT) != FORMAT:
        raise ConfigError(f"{source}: format: expected {FORMAT!r}, got {d.get('format')!r}")
    if d.get("version", VERSION) != VERSION:
        raise ConfigError(f"{source}: version: expected {VERSION}, got {d.get('version')!r}")
    if "tasks" not in d:
        raise ConfigError(f"{source}: tasks: missing; expected a list of {', '.join(_tasks())}")
    tasks = _list(d["tasks"], f"{source}: tasks", str, _tasks())
    contexts = d.get("contexts", 1)
    if not isinstance(contexts, int) or isinstance(contexts, bool) or contexts < 1:
        raise ConfigError(f"{source}: contexts: expected a whole number >= 1, got {contexts!r}")
    seed = d.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"{source}: seed: expected a whole number >= 0, got {seed!r}")
    methods = _list(d.get("methods", ["batch"]), f"{source}: methods", str, tuple(METHODS))
    known = {f.name: f for f in fields(InferenceSettings)}
    settings_in = d.get("settings") or {}
    if not isinstance(settings_in, dict):
        raise ConfigError(f"{source}: settings: expected a mapping setting -> list of values")
    settings = {}
    for name, values in settings_in.items():
        if name not in known or name in ("factors", "factor_params"):
            raise ConfigError(f"{source}: settings.{name}: unknown inference setting; expected some of "
                              f"{sorted(n for n in known if n not in ('factors', 'factor_params'))}")
        values = values if isinstance(values, list) else [values]
        if not values:
            raise ConfigError(f"{source}: settings.{name}: expected at least one value")
        default = known[name].default
        for v in values:
            ok = isinstance(v, type(default)) or (isinstance(default, float) and isinstance(v, int))
            if not ok or (isinstance(v, bool) and not isinstance(default, bool)):
                raise ConfigError(f"{source}: settings.{name}: expected {type(default).__name__} values, got {v!r}")
        settings[name] = tuple(float(v) if isinstance(default, float) else v for v in values)
    try:                                   # the values themselves (ranges) through the settings' own checks
        for combo in itertools.product(*settings.values()):
            InferenceSettings.from_dict(dict(zip(settings, combo)), source=source)
    except ConfigError as exc:
        raise ConfigError(f"{source}: settings: {exc}") from None
    for flag in ("obstacles", "simulate"):
        if not isinstance(d.get(flag, flag == "simulate"), bool):
            raise ConfigError(f"{source}: {flag}: expected true or false, got {d[flag]!r}")
    demonstrations = d.get("demonstrations", "ground_truth")
    if demonstrations not in ("ground_truth", "perceived"):
        raise ConfigError(f"{source}: demonstrations: expected ground_truth or perceived, got {demonstrations!r}")
    variants = _list(d["variants"], f"{source}: variants", str) if d.get("variants") else ()
    simulate = d.get("simulate", True)
    plot = d.get("plot") or {}
    if not isinstance(plot, dict) or set(plot) - {"metric", "by"}:
        raise ConfigError(f"{source}: plot: expected a mapping with metric and by")
    metric = plot.get("metric", "success" if simulate else "constraints_met")
    by_allowed = ("task", "variant", "method", "settings", "context")
    by = _list(plot.get("by", ["task", "variant", "method", "settings"]), f"{source}: plot.by", str, by_allowed)
    if not isinstance(metric, str):
        raise ConfigError(f"{source}: plot.metric: expected a record field name, got {metric!r}")
    return SweepSpec(tasks=tasks, contexts=contexts, methods=methods, settings=settings, seed=seed,
                     obstacles=d.get("obstacles", False), variants=tuple(w.lower() for w in variants),
                     demonstrations=demonstrations, simulate=simulate, plot_metric=metric, plot_by=by, source=source)


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep file (YAML through :func:`dbnimit.fileio.load_yaml`)."""
    from ..fileio import load_yaml

    return spec_from_dict(load_yaml(path), source=str(Path(path)))


def plan_items(spec: SweepSpec) -> tuple[list, dict]:
    """The items of ``spec`` in their fixed order and each task's (variant label, context) list (no skills yet:
    contexts are cheap to draw, skills are not)."""
    from ..execution import sample_contexts
    from .items import make_items
    from .study import labelled_contexts

    variants, params = {}, []
    grid = spec.setting_grid()
    for name in spec.tasks:
        variants[name] = labelled_contexts(sample_contexts(name, spec.contexts, seed=spec.seed + 100), name,
                                   obstacles=spec.obstacles)
        for k, (label, context) in enumerate(variants[name]):
            if spec.variants and not any(w in label.lower() for w in spec.variants):
                continue
            for method in spec.methods:
                for combo in grid:
                    # variant, context seed and demonstrations: what the item's result depends on besides its index,
                    # so a journal record is reused only for the same context and skill (the fingerprint)
                    params.append({"task": name, "index": k, "variant": label, "context": context.seed,
                                   "demonstrations": spec.demonstrations, "method": method, "settings": combo,
                                   "simulate": spec.simulate})
    if not params:
        raise ConfigError(f"{spec.source}: variants: no variant label contains any of {list(spec.variants)}")
    return make_items(params, spec.seed), variants


def learn_skills(spec: SweepSpec, tasks: Sequence[str], progress: bool = True, *, workers: int | None = None,
                 ray: str | None = None) -> dict:
    """One skill per task name, learned from the HAL demonstrator as ``spec.demonstrations`` says, in the
    sweep's workers (``workers``, ``ray`` as :func:`dbnimit.sweep.run_items` takes them)."""
    from .study import learn_task_skills

    tasks = list(tasks)
    if progress and tasks:
        print(f"learning {', '.join(tasks)} from the HAL demonstrator ({spec.demonstrations.replace('_', ' ')})",
              flush=True)
    return learn_task_skills(tasks, spec.seed, spec.demonstrations == "perceived", workers=workers, ray=ray)


def build(spec: SweepSpec, progress: bool = True, done: Iterable[int] = ()) -> tuple[list, dict]:
    """The items of ``spec`` and their shared data: the contexts, and a skill for every task that has an item
    not in ``done`` (indices of items already computed, e.g. from a resumed journal)."""
    items, variants = plan_items(spec)
    finished = set(done)
    needed = [name for name in spec.tasks if any(i.params["task"] == name for i in items if i.index not in finished)]
    return items, {"skills": learn_skills(spec, needed, progress), "variants": variants}
