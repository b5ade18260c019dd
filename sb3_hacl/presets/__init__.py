"""
The registered presets and the executors' defaults, read from the data beside this module: one
JSON file per task family (``*.json``) and one per algorithm (``executors/<algo>.json``), shipped
with the package. docs/presets.md says why each value is what it is. Also how a config argument
(a config, a dict of fields, a preset name) becomes a :class:`~sb3_hacl.config.HACLConfig`.
"""

from __future__ import annotations

from typing import Any, Optional, Union

from sb3_hacl.config import HACLConfig

#: the file format of a preset file (``sb3_hacl/presets/*.json``)
PRESET_FORMAT = "sb3-hacl/presets"


def load_presets(folder: Any = None) -> tuple[dict[str, HACLConfig], dict[str, str], dict[str, str]]:
    """
    The presets, read from data: one JSON file per task family in ``sb3_hacl/presets/`` (shipped
    with the package; docs/presets.md says why each value is what it is). A preset is ``{"base":
    name, "groups": [...], "fields": {...}}``: its base preset's values (the defaults without one),
    then each named field group of ``groups.json``, then its own fields.

    :param folder: where the files are (default: the package's)
    :returns: ``(presets by name, the preset each task id uses, the file each preset comes from)``
    :raises ValueError: naming the file, for a malformed file, a name given twice, an unknown base
        or group, or a cycle of bases
    """
    import importlib.resources
    import json

    folder = importlib.resources.files("sb3_hacl.presets") if folder is None else folder
    groups = json.loads((folder / "groups.json").read_text())["groups"]
    raw: dict[str, dict[str, Any]] = {}
    tasks: dict[str, str] = {}
    source: dict[str, str] = {}
    for entry in sorted(folder.iterdir(), key=lambda item: item.name):
        if not entry.name.endswith(".json") or entry.name == "groups.json":
            continue
        data = json.loads(entry.read_text())
        if not isinstance(data, dict) or data.get("format") != PRESET_FORMAT or not isinstance(data.get("presets"), dict):
            raise ValueError(f"preset file {entry.name}: not a {PRESET_FORMAT} file")
        for name, spec in data["presets"].items():
            if name in raw:
                raise ValueError(f"preset file {entry.name}: preset {name!r} is defined in {source[name]} already")
            raw[name], source[name] = spec, entry.name
        tasks.update(data.get("tasks", {}))
    presets: dict[str, HACLConfig] = {}

    def build(name: str, chain: tuple[str, ...]) -> HACLConfig:
        if name in presets:
            return presets[name]
        if name in chain:
            raise ValueError(f"preset file {source[chain[0]]}: the bases of {chain[0]!r} form a cycle through {name!r}")
        spec = raw[name]
        base = spec.get("base")
        if base is not None and base not in raw:
            raise ValueError(f"preset file {source[name]}: preset {name!r} has the unknown base {base!r}")
        values = build(base, (*chain, name)).to_dict() if base is not None else {}
        for group in spec.get("groups", []):
            if group not in groups:
                raise ValueError(f"preset file {source[name]}: preset {name!r} names the unknown group {group!r}")
            values.update(groups[group])
        values.update(spec.get("fields", {}))
        presets[name] = HACLConfig.from_dict(values)
        return presets[name]

    for name in raw:
        build(name, ())
    unknown = sorted({preset for preset in tasks.values() if preset not in presets})
    if unknown:
        raise ValueError(f"preset files: tasks use the unknown presets {unknown}")
    return {name: presets[name] for name in raw}, tasks, source


#: the file format of an executor defaults file (``sb3_hacl/presets/executors/<algo>.json``)
EXECUTOR_FORMAT = "sb3-hacl/executor"


def load_executor_defaults(folder: Any = None) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """
    The executors' default hyperparameters, read from data: one JSON file per algorithm in
    ``sb3_hacl/presets/executors/``, with ``"flat"`` (the small tasks' vector inputs) and, where
    tuned for it, ``"image"`` (SB3's NatureCNN on frames).

    :param folder: where the files are (default: the package's)
    :returns: ``(flat defaults by algorithm, image defaults by algorithm)``
    :raises ValueError: naming the file, for one that is not an executor defaults file
    """
    import importlib.resources
    import json

    folder = importlib.resources.files("sb3_hacl.presets") / "executors" if folder is None else folder
    flat: dict[str, dict[str, Any]] = {}
    image: dict[str, dict[str, Any]] = {}
    for entry in sorted(folder.iterdir(), key=lambda item: item.name):
        if not entry.name.endswith(".json"):
            continue
        data = json.loads(entry.read_text())
        if not isinstance(data, dict) or data.get("format") != EXECUTOR_FORMAT or not isinstance(data.get("flat"), dict):
            raise ValueError(f"executor defaults file {entry.name}: not a {EXECUTOR_FORMAT} file with a 'flat' object")
        algo = entry.name[: -len(".json")]
        flat[algo] = data["flat"]
        if isinstance(data.get("image"), dict):
            image[algo] = data["image"]
    return flat, image


#: Every preset by name, from ``sb3_hacl/presets/*.json``: Table B.4 as published (``*-paper``)
#: and ours (docs/presets.md holds why each is what it is, and the tuning history)
PRESETS, TASK_PRESETS, _PRESET_FILES = load_presets()
#: Table B.4 of the paper, as published (its learning rate 5e-5 was for Adam on A3C)
PAPER_PRESETS: dict[str, HACLConfig] = {name: PRESETS[name] for name, file in _PRESET_FILES.items() if file == "paper.json"}

#: the preset chosen from the env itself (:mod:`sb3_hacl.auto`): the default of ``HACL`` and the CLI
AUTO_PRESET = "auto"


def get_preset(name: str) -> HACLConfig:
    """A preset by name (see :data:`PRESETS`; ``"auto"`` needs the env, so only ``HACL`` resolves it)."""
    if name == AUTO_PRESET:
        raise ValueError("the 'auto' preset is chosen from the env: pass it to HACL(env, config='auto'), not get_preset")
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {sorted([AUTO_PRESET, *PRESETS])}")
    return PRESETS[name]


def auto_overrides(config: Union[HACLConfig, dict[str, Any], str, None]) -> Optional[dict[str, Any]]:
    """
    The fields a user set over ``auto`` if ``config`` asks for it (``None``, ``"auto"``, or a dict
    ``{"preset": "auto", field: value, ...}``), else ``None``.
    """
    if config is None or config == AUTO_PRESET:
        return {}
    if isinstance(config, dict) and config.get("preset") == AUTO_PRESET:
        fields = {key: value for key, value in config.items() if key != "preset"}
        HACLConfig._check_known(fields)
        return fields
    return None


def resolve_config(config: Union[HACLConfig, dict[str, Any], str, None]) -> HACLConfig:
    """
    A config from a config, a dict of its fields (e.g. from YAML) over the defaults or over the
    preset its ``"preset"`` key names, a preset name, or ``None`` (the defaults). The ``auto``
    preset needs the env: :class:`~sb3_hacl.hacl.HACL` resolves it.
    """
    if config is None:
        return HACLConfig()
    if isinstance(config, HACLConfig):
        return config
    if isinstance(config, str):
        return get_preset(config)
    if isinstance(config, dict):
        if "preset" in config:
            fields = {key: value for key, value in config.items() if key != "preset"}
            HACLConfig._check_known(fields)
            return get_preset(config["preset"]).replace(**fields)
        return HACLConfig.from_dict(config)
    raise TypeError(f"config must be an HACLConfig, a dict of its fields or a preset name, got {type(config).__name__}")
