"""Experiment configuration: scenario, world, learner, seeding, runtime and network, from
TOML or defaults.

A TOML file mirrors :class:`ExperimentConfig`::

    scenario = "honeypot"     # or "matrix", "pettingzoo", "package.module:attribute"
    seed = 0
    episodes = 1

    [world]                   # the scenario's world parameters
    scenario = "behind"
    n_agents = 4

    [learner]                 # the scenario's learner parameters
    rho = 0.95

Unknown keys and out-of-range values are refused with an error that names the field.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from comms.params import NetworkParams, RuntimeParams
from comms.topology import EdgeListError, adjacency
from experiments.errors import ConfigError
from experiments.scenarios import Scenario, ScenarioError, resolve

#: The scenario of a config that names none: the paper's.
DEFAULT_SCENARIO = "honeypot"


class ExperimentConfig(BaseModel):
    """One experiment: the scenario, its world and learners, the seed and the number of
    episodes, and how the runtime and the network carry it.

    ``world`` and ``learner`` are validated by the scenario's own models
    (:attr:`~experiments.scenarios.Scenario.world_params`, ``learner_params``).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    scenario: str = Field(
        DEFAULT_SCENARIO, description="the scenario: honeypot, matrix, pettingzoo, or "
        "package.module:attribute naming your own")
    seed: int = Field(0, ge=0, description="root seed of the run")
    episodes: int = Field(1, ge=1, le=100_000, description="episodes, seeds seed … seed+K−1")
    world: Any = Field(None, description="the scenario's world (its [world] table)")
    learner: Any = Field(None, description="the scenario's learners (its [learner] table)")
    runtime: RuntimeParams = Field(default_factory=RuntimeParams)
    network: NetworkParams = Field(default_factory=NetworkParams)

    @model_validator(mode="before")
    @classmethod
    def _scenario_tables(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        name = data.get("scenario", DEFAULT_SCENARIO)
        try:
            plugin = resolve(name)
        except ScenarioError as exc:
            raise ValidationError.from_exception_data("ExperimentConfig", [
                {"type": "value_error", "loc": ("scenario",), "input": name,
                 "ctx": {"error": exc}}]) from None
        out = dict(data)
        errors: list[InitErrorDetails] = []
        for table, model in (("world", plugin.world_params), ("learner", plugin.learner_params)):
            value = data.get(table, {})
            if isinstance(value, model):
                continue
            unknown = _unknown_fields(model, value, (table,))
            if unknown:
                errors += unknown
                continue
            try:
                out[table] = model.model_validate(value)
            except ValidationError as exc:
                errors += _located(table, exc)
        if errors:
            raise ValidationError.from_exception_data("ExperimentConfig", errors)
        return out

    @model_validator(mode="after")
    def _topology_fits_the_agents(self) -> ExperimentConfig:
        """An edge list (or a grid) that names agents the world lacks is refused here, not
        in a decoy process minutes later."""
        topology = self.network.topology
        if topology.name == "range" and self.plugin.position is None:
            raise ValueError(f"network.topology: a range-limited topology needs a share "
                             f"field that locates an agent, and scenario "
                             f"{self.scenario!r} declares none (Scenario.position)")
        try:
            adjacency(topology.inlined(), self.n_agents, self.seed)
        except (EdgeListError, OSError) as exc:
            raise ValueError(f"network.topology: {exc}") from exc
        return self

    @property
    def plugin(self) -> Scenario:
        """The scenario's plug-in."""
        return resolve(self.scenario)

    @property
    def n_agents(self) -> int:
        """How many agents the world has."""
        return int(self.world.n_agents)

    def with_scheme(self, scheme: str) -> ExperimentConfig:
        """This config with the learner overridden by one of the scenario's schemes
        (:attr:`~experiments.scenarios.Scenario.schemes`: the honeypot's are Table 1's)."""
        plugin = self.plugin
        if scheme not in plugin.schemes:
            have = sorted(plugin.schemes) or "none"
            raise ConfigError(f"unknown scheme {scheme!r} of scenario {self.scenario!r}; "
                              f"its schemes: {have}")
        learner = plugin.learner_params.model_validate(
            {**self.learner.model_dump(), **plugin.schemes[scheme]})
        return self.model_copy(update={"learner": learner})


def _unknown_fields(model: type[BaseModel], value: Any, loc: tuple[str, ...]
                   ) -> list[InitErrorDetails]:
    """The keys of ``value`` that ``model`` has no field for (in the tables of its fields
    that are models too), as errors at their place: a scenario's model that would ignore
    them (a plain ``BaseModel`` does) must not run with its defaults instead."""
    if not isinstance(value, dict):
        return []
    fields = model.model_fields
    names = {f.alias or n for n, f in fields.items()} | set(fields)
    errors: list[InitErrorDetails] = []
    for key, item in value.items():
        if key not in names:
            errors.append({"type": "extra_forbidden", "loc": (*loc, key), "input": item})
            continue
        info = fields.get(key)
        inner = info.annotation if info is not None else None
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            errors += _unknown_fields(inner, item, (*loc, key))
    return errors


def _located(table: str, exc: ValidationError) -> list[InitErrorDetails]:
    """The errors of a scenario's table, located under ``table``."""
    return [{"type": e["type"], "loc": (table, *e["loc"]), "input": e["input"],
             **({"ctx": e["ctx"]} if "ctx" in e else {})}  # type: ignore[typeddict-item]
            for e in exc.errors()]


#: How pydantic's bound errors read in decoynet's messages.
_BOUNDS = {"greater_than_equal": ">=", "greater_than": ">", "less_than_equal": "<=",
           "less_than": "<"}


def field_notes(model: BaseModel, prefix: str = "") -> dict[str, str]:
    """Each field of ``model`` and of the models inside it, dotted, with what it means
    (its description, else its docstring's line) and what it allows (choices, bounds)."""
    notes: dict[str, str] = {}
    docs = _attribute_docs(type(model))
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            notes.update(field_notes(value, f"{prefix}{name}."))
            continue
        meaning = info.description or docs.get(name, "")
        unit = next((u for suffix, u in _UNITS if name.endswith(suffix)), None)
        parts = [f"{meaning} [{unit}]" if unit and meaning else meaning or
                 (f"[{unit}]" if unit else "")]
        choices = get_args(info.annotation) if get_origin(info.annotation) is Literal else ()
        if choices:
            parts.append("one of " + ", ".join(map(str, choices)))
        bounds = _bounds_of(info)
        if bounds:
            parts.append(bounds)
        text = "; ".join(p for p in parts if p)
        if text:
            notes[f"{prefix}{name}"] = text
    return notes


#: The unit a field's name ends with.
_UNITS = (("_mps", "m/s"), ("_ms", "ms"), ("_deg", "degrees"), ("_s", "s"), ("_m", "m"),
          ("_ticks", "ticks"), ("_mib", "MiB"))


def _attribute_docs(cls: type) -> dict[str, str]:
    """``name: text`` lines of a class docstring's Attributes section, first line each."""
    out: dict[str, str] = {}
    for line in (cls.__doc__ or "").splitlines():
        name, sep, text = line.strip().partition(": ")
        if sep and name.isidentifier() and text:
            out.setdefault(name, text.rstrip())
    return out


def _bounds(info: Any) -> list[tuple[str, float]]:
    """A field's numeric constraints as ``(">=", 0.0)`` pairs, in its metadata's order."""
    return [(op, getattr(m, attr)) for m in info.metadata
            for attr, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"))
            if isinstance(getattr(m, attr, None), int | float)]


def _bounds_of(info: Any) -> str | None:
    """``">= 0, <= 1"`` from a field's constraints, or None."""
    return ", ".join(f"{op} {v:g}" for op, v in _bounds(info)) or None


def _field_bounds(loc: tuple[Any, ...]) -> str | None:
    """``">= 0 and <= 1"`` for the field at ``loc`` of the config's own models, when it has
    a bound on each side (None otherwise)."""
    model: Any = ExperimentConfig
    info = None
    for name in loc:
        fields = getattr(model, "model_fields", {})
        if name not in fields:
            return None
        info = fields[name]
        model = info.annotation
    if info is None:
        return None
    bounds = _bounds(info)
    low = next((f"{op} {v:g}" for op, v in bounds if op[0] == ">"), None)
    high = next((f"{op} {v:g}" for op, v in bounds if op[0] == "<"), None)
    return f"{low} and {high}" if low and high else None


def _what_is_wrong(err: Any) -> str:
    """An error's message in plain words, with the value given (once)."""
    msg = str(err["msg"]).removeprefix("Value error, ").removeprefix("Assertion failed, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown field"
    bound = _BOUNDS.get(err["type"])
    if bound is not None:
        both = _field_bounds(tuple(err["loc"]))
        msg = f"must be {both or bound + ' ' + str(next(iter(err['ctx'].values())))}"
    given = err.get("input")
    shown = given if isinstance(given, (list, tuple)) else [given]
    if isinstance(given, dict):  # a whole table: the message says which field
        return msg
    if "got " not in msg and not any(repr(x) in msg for x in shown):
        msg += f" (got {given!r})"
    return msg


def format_validation_error(exc: ValidationError, source: str,
                            flags: dict[str, str] | None = None) -> str:
    """One line per invalid field: the flag that set it (from ``flags``, dotted path →
    flag) or its dotted path, what is wrong and the value given."""
    lines: list[str] = []
    for err in exc.errors():
        path = ".".join(str(p) for p in err["loc"])
        flag = (flags or {}).get(path)
        if flag:
            lines.append(f"{flag}: {_what_is_wrong(err)}")
        else:  # a check of the whole config names its fields itself
            lines.append(f"  {path + ': ' if path else ''}{_what_is_wrong(err)}")
    if all(not line.startswith(" ") for line in lines):
        return "\n".join(lines)  # every mistake was a flag: the flags say where
    return "\n".join([f"invalid configuration in {source}:", *lines])


def build_config(data: dict[str, Any], source: str = "<config>",
                 flags: dict[str, str] | None = None) -> ExperimentConfig:
    """Validate a mapping into an :class:`ExperimentConfig`, or raise :class:`ConfigError`
    naming the field, or the flag in ``flags`` (dotted path → flag) that set it."""
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source, flags)) from exc


def read_toml(path: Path, what: str = "config") -> dict[str, Any]:
    """A TOML file as a mapping, or a :class:`ConfigError` that says what is wrong."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{what} file not found: {path}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from exc


def set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``data["a"]["b"] = value`` for ``dotted = "a.b"``, making tables on the way."""
    node = data
    *parents, leaf = dotted.split(".")
    for key in parents:
        node = node.setdefault(key, {})
    node[leaf] = value


def load_config(path: Path | None, overrides: dict[str, Any] | None = None,
                flags: dict[str, str] | None = None) -> ExperimentConfig:
    """Read a TOML config (or the defaults when ``path`` is None) and apply overrides.

    ``overrides`` maps dotted field paths (``"world.scenario"``) to values; ``flags``, the
    same paths to the command-line flags that set them, for the error messages.
    """
    data = read_toml(path) if path is not None else {}
    for dotted, value in (overrides or {}).items():
        set_dotted(data, dotted, value)
    return build_config(data, str(path) if path is not None else "defaults", flags)
