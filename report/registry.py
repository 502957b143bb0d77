"""The report's controllers: ``{name: Entry}``, the one place to add one, and ``load_controller``.

The baselines are those of :mod:`baselines.registry` that :data:`SHOWN` lists (a baseline is added there, and
shown here with one line); another controller is added with one :func:`register` call: a name, its family
(``pid``, ``mpc``, ``rl`` or ``hybrid``: a policy inside a model-based planner) and a factory
``make(cfg, seed) -> controller`` that builds it for the env configuration a scenario runs on (``cfg``, a
:class:`hydro_gym.envs.TaskConfig`).
Trained agents are not listed here but in ``agents/pretrained/manifest.json`` (name, seeds, run folders); an
agent given on the command line or to :func:`report.run.report_for_agent` becomes an entry
through :func:`agent_entry`.

``load_controller(name_or_path)`` gives a protocol controller for any name of the registry, any
agent name of the manifest (its first seed), or any agent run folder or ``model.zip``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.policy import find_agent, load_agent
from baselines import registry as baselines_registry
from hydro_gym.envs import TaskConfig

__all__ = [
    "FAMILIES",
    "Entry",
    "REGISTRY",
    "ReportError",
    "register",
    "SHOWN",
    "baseline_entry",
    "agent_entry",
    "manifest_entries",
    "load_controller",
    "PRETRAINED",
]

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
FAMILIES = ("pid", "mpc", "rl", "hybrid")
Factory = Callable[[TaskConfig, int], Any]


class ReportError(ValueError):
    """A report that cannot be made as asked (missing agents, partial seed sets, a wrong agent)."""


@dataclass(frozen=True)
class Entry:
    """One controller of the report.

    Attributes:
        name: its label in every table, figure and JSON row.
        family: "pid" | "mpc" | "rl" | "hybrid" (a learned policy inside a model-based planner).
        make: ``make(cfg, seed)`` builds the controller for the env configuration ``cfg``.
        description: one line for the report.
        seeds: the seeds run and averaged (agents: the training seeds; others: one).
        scenarios: the only scenarios it runs (None: all).
        cached: rows are cached by content hash (slow controllers: MPC).
        in_grid: whether it is run over the robustness grid.
        paths: agents only: the model file of each seed.
        ceiling: the privileged controller every row's ``ceiling_ratio`` divides by.
        trim: agents only: the set runs inside :class:`baselines.trim.StictionTrim` (the manifest's ``"trim"``).
    """

    name: str
    family: str
    make: Factory
    description: str
    seeds: tuple[int, ...] = (0,)
    scenarios: tuple[str, ...] | None = None
    cached: bool = False
    in_grid: bool = True
    paths: tuple[str, ...] = ()
    ceiling: bool = False
    trim: bool = False

    def __post_init__(self) -> None:
        """Check the family."""
        if self.family not in FAMILIES:
            raise ValueError(f"{self.name}: family must be one of {FAMILIES}, got {self.family!r}")


REGISTRY: dict[str, Entry] = {}


def register(entry: Entry) -> Entry:
    """Add ``entry`` to :data:`REGISTRY` (a name registered twice is an error)."""
    if entry.name in REGISTRY:
        raise ValueError(f"controller {entry.name!r} is registered twice")
    REGISTRY[entry.name] = entry
    return entry


#: The baselines the report runs, in its order, with how the report runs each (``baselines.registry`` builds
#: them): slow ones are cached, and the ceiling and the nominal MPC skip the robustness grid.
SHOWN: dict[str, dict[str, bool]] = {
    "paper_pid": {},
    "tuned_pid_robust": {},
    "tuned_pid_fc": {},
    "lqi_adaptive": {},
    "mpc_adaptive": {"cached": True},
    "mpc_oracle": {"cached": True, "in_grid": False},
    "mpc_nominal": {"cached": True, "in_grid": False},
}


def baseline_entry(name: str, cached: bool = False, in_grid: bool = True) -> Entry:
    """The report's entry of the baseline ``name`` of :data:`baselines.registry.BASELINES`."""
    b = baselines_registry.get(name)
    return Entry(b.name, b.family, b.make, b.description, cached=cached, in_grid=in_grid, ceiling=b.role == "ceiling")


for _name, _how in SHOWN.items():
    register(baseline_entry(_name, **_how))


# --------------------------------------------------------------------------- agents
_LOADED: dict[str, Any] = {}


def _agent_factory(paths: dict[int, str], label: str, trim: bool = False) -> Factory:
    """``make(cfg, seed)`` for an agent set: each seed's model, loaded once (the policy is stateless); with
    ``trim``, inside a :class:`baselines.trim.StictionTrim` built for each ``cfg`` (its period and voltage)."""

    def make(cfg: TaskConfig, seed: int) -> Any:
        key = f"{Path(paths[seed]).resolve()}::{label}"
        if key not in _LOADED:
            _LOADED[key] = load_agent(paths[seed], name=label)
        if trim:
            from baselines.trim import StictionTrim

            return StictionTrim(_LOADED[key], cfg)
        return _LOADED[key]

    return make


def agent_entry(
    paths: list[str], name: str | None = None, algo: str | None = None, kinds: tuple[str, ...] | None = None
) -> Entry:
    """An entry for agents given as model files or run folders (one per seed), all of one kind.

    Args:
        paths: model ``.zip`` files or run folders.
        name: the label the caller gives them (``--ppo`` gives "ppo"); refused if it is not what
            the agents are (a SAC model as ``ppo``, a residual run as ``ppo``). Default: their own
            label (from the model file and ``run.json``).
        algo: the algorithm the caller expects.
        kinds: the agent labels accepted under ``name`` (default: ``name`` alone); ``--sac`` takes a plain
            ``sac`` run and a ``sac_residual`` one (the shipped SAC's incremental action).

    Raises:
        ReportError: an agent is missing or unreadable, or not what ``name``/``algo`` say.
    """
    files = []
    for p in paths:
        try:
            f = find_agent(p)
        except ValueError as exc:
            raise ReportError(str(exc)) from exc
        if algo is not None and f.algo != algo:
            raise ReportError(f"{f.model} is a {f.algo.upper()} model, given as {algo}")
        if name is not None and f.label not in (kinds or (name,)):
            raise ReportError(
                f"{f.model} is a {f.label} agent (from the model file and its run.json or rl-zoo3 config.yml), "
                f"given as {name}"
            )
        files.append(f)
    if not files:
        raise ReportError(f"no agent files given for {name or algo}")
    labels = {f.label for f in files}
    if len(labels) > 1:
        raise ReportError(f"agents of different kinds in one set: {sorted(labels)}")
    label = name or labels.pop()
    seeds = tuple(int(f.run.get("args", {}).get("seed", k)) if f.run else k for k, f in enumerate(files))
    if len(set(seeds)) < len(seeds):  # two runs of one seed: number them instead
        seeds = tuple(range(len(files)))
    by_seed = {s: str(f.model) for s, f in zip(seeds, files, strict=True)}
    return Entry(
        label,
        "rl",
        _agent_factory(by_seed, label),
        f"trained {label} agent(s): {', '.join(str(f.model) for f in files)}",
        seeds=seeds,
        paths=tuple(by_seed[s] for s in seeds),
    )


def read_manifest(pretrained: Path = PRETRAINED) -> dict[str, Any]:
    """The shipped agents' manifest, ``{name: {"seeds": [...], "folder": "..._seed{seed}", "kind": ...}}``.

    ``kind`` (optional, default the set's name) is what the agents are, as their model file and
    ``run.json`` say (``ppo``, ``sac``, ``ppo_residual``); a set whose agents are of another kind is refused.

    Raises:
        ReportError: no manifest (``agents/pretrained`` missing) or an unreadable one.
    """
    f = pretrained / "manifest.json"
    if not f.is_file():
        raise ReportError(
            f"{f} not found: the shipped agents are missing (restore {pretrained}, pass agents with --ppo/--sac/"
            "--ppo-residual, or choose --controllers without agents)"
        )
    try:
        data = json.loads(f.read_text())
        agents = data["agents"]
        for spec in agents.values():
            [int(s) for s in spec["seeds"]]
            str(spec["folder"]).format(seed=0)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ReportError(f"{f} is not a valid agents manifest ({type(exc).__name__}: {exc})") from exc
    return dict(agents)


def manifest_entries(
    names: list[str] | None = None, allow_partial: bool = False, pretrained: Path = PRETRAINED
) -> tuple[list[Entry], dict[str, dict[str, Any]]]:
    """Entries of the shipped agent sets, each with every seed its manifest lists.

    Args:
        names: only these sets (default: every set of the manifest).
        allow_partial: report a set with seeds missing on the seeds present, instead of refusing.
        pretrained: the folder of the manifest.

    Returns:
        The entries, and per set ``{"seeds": used, "manifest_seeds": listed, "missing": [...]}``.

    Raises:
        ReportError: no manifest; a set with a missing seed (unless ``allow_partial``); a set
            with no seed at all.
    """
    manifest = read_manifest(pretrained)
    unknown = sorted(set(names or ()) - set(manifest))
    if unknown:
        raise ReportError(f"agent set(s) {unknown} not in {pretrained / 'manifest.json'} (it lists {sorted(manifest)})")
    entries, seeds_info = [], {}
    for name in names if names is not None else list(manifest):
        listed = [int(s) for s in manifest[name]["seeds"]]
        folder = manifest[name]["folder"]
        present: list[tuple[int, Path]] = []
        missing: list[tuple[int, Path]] = []
        for s in listed:
            d = pretrained / folder.format(seed=s)
            (present if (d / "model.zip").is_file() else missing).append((s, d))
        if missing and not allow_partial:
            raise ReportError(
                f"agent set {name}: the manifest lists seeds {listed} but "
                + ", ".join(str(d / "model.zip") for _, d in missing)
                + " is missing (pass --allow-partial to report on seeds "
                + f"{[s for s, _ in present]})"
            )
        if not present:
            raise ReportError(f"agent set {name}: none of the seeds {listed} is present in {pretrained}")
        # "kind": what the agents are (ppo, sac, ppo_residual), when the set's name says more (ppo_v0)
        entry = agent_entry([str(d) for _, d in present], name=str(manifest[name].get("kind", name)))
        # the manifest's seed numbers, whatever run.json says
        by_seed = dict(zip([s for s, _ in present], entry.paths, strict=True))
        trim = manifest[name].get("trim", False)
        if not isinstance(trim, bool):
            raise ReportError(f'agent set {name}: "trim" must be true or false, got {trim!r}')
        family = manifest[name].get("family", "rl")
        if family not in ("rl", "hybrid"):
            raise ReportError(f'agent set {name}: "family" must be "rl" or "hybrid", got {family!r}')
        entries.append(
            Entry(
                name,
                family,
                _agent_factory(by_seed, name, trim),
                entry.description + (" inside baselines.trim.StictionTrim" if trim else ""),
                seeds=tuple(by_seed),
                paths=tuple(by_seed.values()),
                trim=trim,
            )
        )
        seeds_info[name] = {"seeds": list(by_seed), "manifest_seeds": listed, "missing": [s for s, _ in missing]}
    return entries, seeds_info


def load_controller(
    name_or_path: str | Path, seed: int | None = None, cfg: TaskConfig | None = None, trusted: bool = False
) -> Any:
    """A protocol controller for a registered name, a shipped agent name, or an agent folder / ``model.zip``.

    Args:
        name_or_path: a registered baseline (``paper_pid``, ``tuned_pid_robust``, ``tuned_pid_fc``,
            ``lqi_adaptive``, ``mpc_adaptive``, ``mpc_oracle``, ``mpc_nominal``); a shipped agent set
            (``ppo``, ``sac``, ``ppo_residual_trim``; ``seed`` picks one, default the first); or a path.
        seed: the seed (agents: the training seed of the set; others: the controller's seed).
        cfg: the env configuration to build for (default ``TaskConfig()``).
        trusted: for a path, ``agents.policy.load_agent``'s: unpickle (only a folder you trust).

    Raises:
        ValueError: an unknown name, or an agent that cannot be loaded (see ``agents.policy``).
    """
    c = TaskConfig() if cfg is None else cfg
    key = str(name_or_path)
    if key in REGISTRY:
        return REGISTRY[key].make(c, 0 if seed is None else seed)
    path = Path(name_or_path)
    if not path.exists() and not path.with_name(path.name + ".zip").exists():
        try:
            manifest = read_manifest()
        except ReportError:
            manifest = {}
        if key in manifest:
            entries, _ = manifest_entries([key], allow_partial=True)
            e = entries[0]
            s = e.seeds[0] if seed is None else seed
            if s not in e.seeds:
                raise ValueError(f"agent set {key} has no seed {s} (present: {list(e.seeds)})")
            return e.make(c, s)
        known = sorted(REGISTRY) + sorted(manifest)
        raise ValueError(f"unknown controller {key!r}: not a file or folder, and not one of {known}")
    return load_agent(path, trusted=trusted)


def make_shipped(name: str, seed: int = 0, cfg: TaskConfig | None = None) -> Any:
    """A leaderboard row's controller built for ``cfg``: the entry point the shipped leaderboard names.

    ``python -m hydro_gym.benchmark NAME`` builds a shipped row through this (``report.registry:make_shipped``
    in ``hydro_gym/benchmark/leaderboard.json``), as Gymnasium builds an env from its ``entry_point``.
    """
    return load_controller(name, seed=seed, cfg=cfg)
