"""The resolved configuration of a run: one frozen dataclass per layer, loaded from TOML.

``Config`` nests the layers' own dataclasses (``sim`` with ``ground`` and ``actuators``,
``gait`` with ``pattern``, ``reward``, ``rlpf``, ``run``). A TOML file may set any subset;
unknown keys are an error (a typo must not be silently ignored). The resolved configuration
is saved beside every result (``run.json``) and can be rebuilt from it exactly.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from comanwalk import limits
from comanwalk.errors import ConfigError
from comanwalk.gait.planner import GaitConfig
from comanwalk.outcome.reward import RewardConfig
from comanwalk.physics.actuators import SERVO_HELP as _SERVO_HELP
from comanwalk.search.rlpf import RLPFConfig
from comanwalk.sim.config import SimConfig


@dataclass(frozen=True)
class RunConfig:
    """Experiment settings.

    Attributes:
        speed_mps: desired walking speed V_d [m/s].
        trials: N, the trial budget.
        seed: run seed (RLPF and every trial's SeedSequence child).
        batch: trials per generation B (fixed, independent of the worker count).
        workers: worker processes (execution only: never changes the trials).
        backend: "loky" (local processes) or "dask" (a Dask distributed cluster).
        scheduler: Dask scheduler address for backend "dask".
        trial_timeout_s: wall-clock watchdog per trial [s] (catches real hangs only).
    """

    speed_mps: float = 0.05
    trials: int = 120
    seed: int = 0
    batch: int = 2
    workers: int = 2
    backend: str = "loky"
    scheduler: str | None = None
    trial_timeout_s: float = 300.0

    def __post_init__(self):
        limits.check_range(
            "run.speed_mps", self.speed_mps, 0.0, limits.MAX_SPEED_MPS, "m/s", error=ConfigError
        )
        limits.check_count("run.trials", self.trials, 1, limits.MAX_TRIALS, error=ConfigError)
        limits.check_count("run.seed", self.seed, 0, 2**63 - 1, error=ConfigError)
        limits.check_count("run.batch", self.batch, 1, limits.MAX_TRIALS, error=ConfigError)
        limits.check_count("run.workers", self.workers, 1, limits.MAX_WORKERS, error=ConfigError)
        limits.check_range(
            "run.trial_timeout_s",
            self.trial_timeout_s,
            0.0,
            limits.MAX_TRIAL_TIMEOUT_S,
            "s",
            error=ConfigError,
        )
        if self.backend not in BACKENDS:
            raise ConfigError(
                f"run.backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}"
            )


@dataclass(frozen=True)
class Config:
    """Everything a run depends on."""

    run: RunConfig = field(default_factory=RunConfig)
    rlpf: RLPFConfig = field(default_factory=RLPFConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    sim: SimConfig = field(default_factory=SimConfig)


#: Keys of ``run`` that only say how trials are executed; they may differ on ``--resume``.
EXECUTION_KEYS = frozenset({"workers", "backend", "scheduler", "trial_timeout_s"})

#: The same keys, dotted: what :func:`comparable` leaves out by default.
EXECUTION = tuple(sorted(f"run.{k}" for k in EXECUTION_KEYS))

#: Where trials run: local worker processes (joblib's loky) or a Dask distributed cluster.
BACKENDS = ("loky", "dask")


def to_dict(obj) -> dict:
    """Plain nested dict (JSON/TOML friendly) of a config dataclass."""
    return dataclasses.asdict(obj)


def plain(d):
    """JSON-normal form of a configuration dict (tuples → lists), for comparing two."""
    return json.loads(json.dumps(d))


def comparable(cfg: Config | dict, ignore: tuple[str, ...] | frozenset = EXECUTION) -> dict:
    """The plain dict of a configuration (a :class:`Config`, or a stored ``run.json["config"]``,
    read into the current schema first by :func:`from_stored`, so that settings added later
    take the value the store was made with), without the dotted keys of ``ignore``
    (``"run.workers"``, or a whole section such as ``"run"``): what two runs must share to
    be the same experiment.

    The default leaves out :data:`EXECUTION`, the settings that may change between sessions
    of one run.

    Raises:
        ConfigError: a dict this version cannot read.
    """
    d = plain(to_dict(cfg if isinstance(cfg, Config) else from_stored(cfg)))
    for key in ignore:
        *path, last = key.split(".")
        node = d
        for part in path:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(last, None)
    return d


def first_difference(a, b, path: str = "") -> str | None:
    """The dotted key of the first (sorted) setting in which two configuration dicts differ,
    a key present in only one of them included; ``None`` if they are equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            sub = f"{path}.{k}" if path else k
            if k not in a or k not in b:
                return sub
            diff = first_difference(a[k], b[k], sub)
            if diff:
                return diff
        return None
    return None if a == b else path


def lookup(d: dict, path: str):
    """The value at a dotted key of a configuration dict, or ``"(absent)"``."""
    for k in path.split("."):
        if not isinstance(d, dict) or k not in d:
            return "(absent)"
        d = d[k]
    return d


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'} must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown setting {where + '.' if where else ''}{unknown[0]}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value = data[f.name]
        hint = hints[f.name]
        key = f"{where}.{f.name}" if where else f.name
        if dataclasses.is_dataclass(hint):
            kwargs[f.name] = _build(hint, value, key)
        else:
            kwargs[f.name] = _coerce(value, hint, key)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        if not (where and message.startswith(f"{where}.")):  # the key is named already
            message = f"{where or 'config'}: {message}"
        raise ConfigError(message) from exc


def _coerce(value, hint, key):
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        return tuple(_coerce(v, args[0] if args else float, key) for v in value)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", ())):
        if value is None:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key) if inner else value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{key} must be finite, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    return value


def _migrate(data: dict) -> dict:
    """Older stores' settings in today's names. ``sim.actuators.gravity_feedforward``
    (before the servo modes) becomes ``servo``: true → "compensated", false → "paper". The
    compensated servo's D term has since been fixed (it now tracks the rate of the
    pre-deflection), so such a store's compensated trials no longer re-simulate exactly."""
    act = data.get("sim", {}).get("actuators") if isinstance(data.get("sim"), dict) else None
    if isinstance(act, dict) and "gravity_feedforward" in act:
        act = dict(act)
        old = act.pop("gravity_feedforward")
        if "servo" not in act and isinstance(old, bool):
            act["servo"] = "compensated" if old else "paper"
        data = {**data, "sim": {**data["sim"], "actuators": act}}
    return data


def from_dict(data: dict) -> Config:
    """Config from a (possibly partial) nested dict; missing values take their defaults."""
    if isinstance(data, dict):
        data = _migrate(data)
    return _build(Config, data, "")


#: Settings added after stores were first written, with the value that every store written
#: before the setting existed was made with. A stored configuration (``run.json``, which
#: holds every setting of its day) that lacks one is read with that value, not with today's
#: default, so that it still describes the trials it holds.
STORED_BEFORE: dict[str, object] = {
    "sim.actuators.drive": "torque",
    "sim.actuators.voltage_limit_v": 40.0,
    "sim.actuators.current_limit_a": 50.0,
    "sim.speed_measure": "hold",
    "sim.actuators.velocity_feedforward": True,
    "sim.rest_wait_max_s": 0.0,
    "sim.rest_speed_mps": 0.01,
    "sim.start": "reference",
}


def from_stored(data: dict) -> Config:
    """Config of a stored run (a complete ``run.json`` configuration): as :func:`from_dict`,
    except that a setting of :data:`STORED_BEFORE` it lacks takes its value from before the
    setting existed.

    Raises:
        ConfigError: a dict this version cannot read.
    """
    if not isinstance(data, dict):
        return from_dict(data)
    data = _migrate(data)
    for dotted, value in STORED_BEFORE.items():
        *path, last = dotted.split(".")
        chain = [data]
        for key in path:
            nxt = chain[-1].get(key) if isinstance(chain[-1], dict) else None
            if not isinstance(nxt, dict):
                break
            chain.append(nxt)
        else:
            if last not in chain[-1]:
                node = {**chain[-1], last: value}
                for parent, key in zip(reversed(chain[:-1]), reversed(path), strict=True):
                    node = {**parent, key: node}
                data = node
    return _build(Config, data, "")


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def with_overrides(cfg: Config, overrides: dict) -> Config:
    """A copy of ``cfg`` with a nested dict of values replaced (validated like a file)."""
    return from_dict(_merge(to_dict(cfg), overrides))


def load(path: str | Path) -> Config:
    """Read a TOML configuration file."""
    path = Path(path)
    if path.is_dir():
        hint = (
            f" (a run directory: its configuration is in {path / 'run.json'}; "
            f"comanwalk learn --resume --out {path} continues it)"
            if (path / "run.json").is_file()
            else ""
        )
        raise ConfigError(f"config file {path} is a directory, not a TOML file{hint}")
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from exc
    return from_dict(data)


def config_toml(cfg: Config) -> str:
    """The resolved configuration as TOML text (tomli-w): every setting of every layer, one
    table per layer in the order of the dataclasses (``[run]``, …, ``[sim.actuators]``). An
    unset setting (None; TOML has no null) is the comment ``# key = (unset)``, which reads
    back as its default, None. :func:`load` of the text gives back ``cfg``.

    Raises:
        ConfigError: an unset setting whose default is not None (it would not read back).
    """
    import tomli_w

    default = to_dict(Config())
    lines: list[str] = []

    def table(d: dict, path: tuple[str, ...], base) -> None:
        if path:
            lines.append(f"\n[{'.'.join(path)}]")
        for key, value in d.items():
            if isinstance(value, dict):
                continue
            if value is None:
                if isinstance(base, dict) and base.get(key) is not None:
                    raise ConfigError(f"{'.'.join((*path, key))} is unset but defaults to a value")
                lines.append(f"# {key} = (unset)")
            else:
                lines.append(tomli_w.dumps({key: value}).rstrip("\n"))
        for key, value in d.items():
            if isinstance(value, dict):
                table(value, (*path, key), base.get(key) if isinstance(base, dict) else None)

    table(to_dict(cfg), (), default)
    return "\n".join(lines).lstrip("\n") + "\n"


#: Help text of every command's ``--servo`` option.
SERVO_HELP = _SERVO_HELP


def with_servo(cfg: Config, servo: str | None) -> Config:
    """``cfg`` with ``sim.actuators.servo`` set to ``servo`` (None: unchanged).

    Raises:
        ConfigError: an unknown servo (the message lists the known ones).
    """
    if servo is None:
        return cfg
    return with_overrides(cfg, {"sim": {"actuators": {"servo": servo}}})


def with_walk_length(cfg: Config, n_steps: int | None) -> Config:
    """``cfg`` with walks of ``n_steps`` steps (``gait.n_steps``; None: unchanged), and the
    simulation-step budget ``sim.max_steps`` scaled with the length when it grows (the
    budget only bounds a trial: it changes none of its numbers).

    Raises:
        ConfigError: a number of steps outside its bounds.
    """
    if n_steps is None:
        return cfg
    n = int(n_steps)
    budget = max(cfg.sim.max_steps, math.ceil(cfg.sim.max_steps * n / max(cfg.gait.n_steps, 1)))
    return with_overrides(cfg, {"gait": {"n_steps": n}, "sim": {"max_steps": budget}})


def _leaf_paths(schema: dict, prefix: str = "") -> list[str]:
    """Every setting's dotted key in a configuration dict, in order."""
    out = []
    for k, v in schema.items():
        if isinstance(v, dict):
            out += _leaf_paths(v, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}")
    return out


def _setting_value(text: str):
    """A ``--set`` value as TOML reads it (``0.05``, ``true``, ``[1, 2]``, ``"link"``), else
    the text itself (so ``servo=link`` needs no quotes)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_settings(pairs: list[str] | tuple[str, ...]) -> dict:
    """The nested overrides of ``section.key=value`` settings (``--set``), each key checked
    against the configuration's schema (an unknown key names the closest known one).

    Raises:
        SettingError: a pair without ``=``, an unknown key, or a key naming a whole section.
    """
    import difflib

    from comanwalk.errors import SettingError

    schema = to_dict(Config())
    over: dict = {}
    for pair in pairs:
        key, sep, text = str(pair).partition("=")
        key = key.strip()
        if not sep or not key:
            raise SettingError(f"--set expects section.key=value, got {pair!r}")
        parts = key.split(".")
        node, where = schema, ""
        for part in parts:
            if not isinstance(node, dict) or part not in node:
                leaves = _leaf_paths(schema)
                # The key written without its section (ground.model for sim.ground.model),
                # else the closest whole key.
                close = [k for k in leaves if k.endswith("." + key)]
                close = close or difflib.get_close_matches(key, leaves, n=1)
                hint = f"; did you mean {close[0]}?" if close else ""
                raise SettingError(f"unknown setting {key}{hint}")
            node, where = node[part], f"{where}{part}."
        if isinstance(node, dict):
            raise SettingError(f"{key} is a section; set one of its keys ({key}.<key>=value)")
        target = over
        for part in parts[:-1]:
            target = target.setdefault(part, {})
        target[parts[-1]] = _setting_value(text.strip())
    return over


def with_settings(cfg: Config, pairs: list[str] | tuple[str, ...] | None) -> Config:
    """``cfg`` with ``section.key=value`` settings applied (:func:`parse_settings`; checked
    like a configuration file). The Python equivalent of ``--set``."""
    if not pairs:
        return cfg
    return with_overrides(cfg, parse_settings(pairs))
