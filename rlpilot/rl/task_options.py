"""Task options over a task preset (rl-zoo3's ``env_kwargs``; ``TrainConfig.env_kwargs``,
``rlpilot train --env-kwargs``, hyper-parameter files): option names checked against the
task of the model (its learning layer's ``Task``, rlpilot/models/<name>/learning.py), YAML
lists made tuples where the task wants tuples. Every problem is a one-line ValueError.

YAML (here and in hyper-parameter files) is read by :func:`load_yaml`: safe types only,
and no aliases (``*name``): a few hundred bytes of nested aliases (the "billion laughs")
would expand to billions of items in anything that walks the value. Messages show
untrusted values through :func:`~rlpilot.errors.bounded_repr` (cut before they are built)."""

from __future__ import annotations

import dataclasses
from typing import Any

from rlpilot import models
from rlpilot.errors import bounded_repr
from rlpilot.rl.task import model_task


def task_class(model: str | models.Model) -> type:
    """The task class of ``model`` (its learning layer's ``Task``)."""
    return models.get(model).learning.Task


def normalise_env_kwargs(model: str, env_kwargs: Any, where: str = "env_kwargs") -> dict[str, Any]:
    """Check the option names against the task of ``model``; lists become tuples where
    the task wants tuples (``goal_range_deg: [-10, 10]``)."""
    if env_kwargs is None:
        return {}
    if not isinstance(env_kwargs, dict) or not all(isinstance(k, str) for k in env_kwargs):
        raise ValueError(f"{where}: expected a mapping of task options, got {_show(env_kwargs)}")
    model = models.get(model)
    fields = {f.name: str(f.type) for f in dataclasses.fields(task_class(model))}
    out = {}
    for k, v in env_kwargs.items():
        if k not in fields:
            raise ValueError(f"{where}: unknown {model.name} task option {bounded_repr(k, 40)}; expected one of "
                             f"{sorted(fields)}")
        out[k] = _typed(v, fields[k], f"{where} {k}")
    return out


def _typed(v: Any, typ: str, where: str) -> Any:
    """``v`` as the task field of type ``typ`` wants it (ints as floats, lists as tuples)."""
    if v is None and typ.endswith("| None"):
        return None
    base = typ.removesuffix(" | None")
    if base == "float" and type(v) in (int, float):
        return float(v)
    if base in ("int", "str", "bool") and type(v).__name__ == base:
        return v
    if base.startswith("tuple[") and isinstance(v, (list, tuple)) \
            and len(v) == base.count(",") + 1 and all(type(x) in (int, float) for x in v):
        return tuple(float(x) for x in v)
    if base == "tuple[str, ...]" and isinstance(v, (list, tuple)) and v and all(type(x) is str for x in v):
        return tuple(v)  # e.g. the 6-DOF turbulence levels: [none, light]
    if not base.startswith(("tuple", "float", "int", "str", "bool")) and (isinstance(v, dict) or hasattr(v, "to_dict")):
        return v  # the observation spec: a mapping of its fields
    raise ValueError(f"{where}: expected {base if base != 'str' else 'a name'}{' or null' if base != typ else ''}, "
                     f"got {_show(v)}")


def task_presets(model: str | models.Model) -> list[str]:
    return sorted(models.get(model).learning.TASK_PRESETS)


def task_of(model: str | models.Model, task: Any, env_kwargs: dict[str, Any] | None = None) -> Any:
    """The task of ``model`` (its learning layer's ``Task``): the preset ``task`` (default
    ``default``; or a task object) with ``env_kwargs`` replaced."""
    model = models.get(model)
    kw = normalise_env_kwargs(model, env_kwargs)
    base = model_task(model, task)
    if isinstance(kw.get("observation"), dict):
        kw["observation"] = type(base.observation).from_dict(kw["observation"])
    try:
        return base.replace(**kw) if kw else base
    except TypeError as exc:  # a value the task's own checks cannot compare
        raise ValueError(f"env_kwargs {sorted(kw)}: expected values the {model.name} task takes, got {_first(exc)}") from None


def plain_value(v: Any) -> Any:
    """Tuples as lists, specs as dicts (what YAML and JSON write)."""
    if isinstance(v, (list, tuple)):
        return [plain_value(x) for x in v]
    if isinstance(v, dict):
        return {k: plain_value(x) for k, x in v.items()}
    return v.to_dict() if hasattr(v, "to_dict") else v


def load_yaml(text: str, where: str, what: str = "YAML", show_text: bool = False) -> Any:
    """``text`` as YAML's safe types, refusing aliases; ValueError ``where: expected
    {what}, got ...`` (one line; ``show_text``: with the start of ``text``) for anything
    that does not parse."""
    import yaml

    try:
        return yaml.load(text, Loader=_loader())
    except (yaml.YAMLError, ValueError, RecursionError) as exc:  # ValueError: an int of > 4300 digits
        why = _first(exc) if isinstance(exc, yaml.YAMLError) else f"{type(exc).__name__}: {_first(exc)}"
        got = f"{bounded_repr(text, 40)} ({why})" if show_text else why
        raise ValueError(f"{where}: expected {what}, got {got}"[:400]) from None


_LOADER: Any = None


def _loader() -> Any:
    """yaml.SafeLoader whose composer refuses an alias (``*name``) where it meets one."""
    global _LOADER
    if _LOADER is None:
        import yaml

        class NoAliasLoader(yaml.SafeLoader):
            def compose_node(self, parent: Any, index: Any) -> Any:
                if self.check_event(yaml.AliasEvent):
                    ev = self.peek_event()
                    raise yaml.composer.ComposerError(
                        None, None, f"an alias *{bounded_repr(ev.anchor, 20).strip(chr(39))} (YAML aliases and "
                        "anchors are not supported: write the values out)", ev.start_mark)
                return super().compose_node(parent, index)

        _LOADER = NoAliasLoader
    return _LOADER


def parse_env_kwargs(items: list[str] | None, model: str | models.Model) -> dict[str, Any]:
    """``["goal_range_deg=[-10,10]", "reward=abs_err:0.25"]`` -> task options (YAML values)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"expected --env-kwargs KEY=VALUE, got {bounded_repr(item)}")
        out[key.strip()] = load_yaml(text, f"--env-kwargs {key.strip()[:40]}", "a YAML value", show_text=True)
    return normalise_env_kwargs(model, out, "--env-kwargs")


def _show(v: Any) -> str:
    return f"{type(v).__name__} {bounded_repr(v)}"


def _first(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:160]
