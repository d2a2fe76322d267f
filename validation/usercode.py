"""A user's own controller: an object with ``tick``, or a class named on the command line.

The run API takes any object with :class:`halfcar_mj.protocol.Controller`'s ``tick``
(:class:`UserObject` gives it the protocol's optional parts). The command line and the
scorecard take a class by name instead, so that every run gets a fresh instance and a
Dask worker can build its own from the name alone:

* ``module:Class`` — ``Class`` of an importable module (``mypkg.ctrl:Skyhook``);
* ``path/to/file.py:Class`` — ``Class`` of a Python file, imported by path.

The class is instantiated once per run with the keyword arguments its constructor takes
among ``params`` (the :class:`~halfcar_mj.params.VehicleParams` the controller is built
for), ``speed_mps`` [m/s] and ``dt`` [s] (the controller period), so a controller can be
written for one car or for any. ``active`` (default True) is read from the class.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import keyword
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from halfcar_mj.errors import InputError, show
from halfcar_mj.loop import controller_name

__all__ = ["UserObject", "UserClass", "is_class_spec", "load_class"]

#: Keyword arguments a user class's constructor may take (the rest are its own defaults).
BUILD_ARGUMENTS = ("params", "speed_mps", "dt")
#: Prefixes of the built-in controller names that also have a colon.
_BUILTIN_PREFIXES = ("oracle", "matched")
_ALLOWED = "module:Class or path/to/file.py:Class, a class with tick(t, y, x_true)"


def _dotted(name: str) -> bool:
    return bool(name) and all(p.isidentifier() and not keyword.iskeyword(p) for p in name.split("."))


def is_class_spec(text: object) -> bool:
    """Whether ``text`` names a user's class (``module:Class`` or ``file.py:Class``).

    ``oracle:…`` and ``matched:…`` are the built-in prefixes, never a module.
    """
    if not isinstance(text, str) or ":" not in text:
        return False
    where, _, cls = text.rpartition(":")
    if not cls.isidentifier() or where in _BUILTIN_PREFIXES:
        return False
    return where.endswith(".py") or _dotted(where)


#: Classes loaded in this process, by spec (a worker loads each once).
_LOADED: dict[str, type] = {}


def load_class(text: str) -> type:
    """The class ``text`` names; :class:`InputError` ``controller`` naming what is wrong."""
    if text in _LOADED:
        return _LOADED[text]
    where, _, name = text.rpartition(":")

    def fail(why: str) -> InputError:
        return InputError("controller", show(text), f"{_ALLOWED} ({why})")

    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise fail(f"no file {where}")
        # A module name of its own per path, so two files called ctrl.py do not collide.
        mod_name = "halfcar_user_" + hashlib.sha1(os.path.abspath(where).encode()).hexdigest()[:12]
        spec = importlib.util.spec_from_file_location(mod_name, path)
        if spec is None or spec.loader is None:
            raise fail(f"{where} is not importable")
        module = importlib.util.module_from_spec(spec)
        sys.modules[mod_name] = module  # dataclasses and pickling look a class's module up
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[mod_name]
            raise fail(f"importing {where} raised {type(exc).__name__}: {exc}") from exc
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise fail(f"no module {where}: {exc}") from None
    cls = getattr(module, name, None)
    if not inspect.isclass(cls):
        raise fail(f"{where} has no class {name}")
    if not callable(getattr(cls, "tick", None)):
        raise fail(f"{name} has no tick method")
    _LOADED[text] = cls
    return cls


class UserObject:
    """A user's object with ``tick``, given the optional parts of the protocol."""

    kind = "user"
    coupling = None
    oracle = False

    def __init__(self, obj: Any) -> None:
        if not callable(getattr(obj, "tick", None)):
            raise InputError("controller", show(obj) if isinstance(obj, (str, bytes, int, float)) else type(obj).__name__,
                             "a controller name, a design .json path, a ControllerSpec or an object with tick(t, y, x_true)")
        _check_events(obj)
        self.obj = obj
        self.name = str(getattr(obj, "name", type(obj).__name__))
        self.active = bool(getattr(obj, "active", True))
        self.source = f"python:{type(obj).__module__}.{type(obj).__qualname__}"

    def build(self, params: Any, *, speed_mps: float, dt: float, road: Any = None,  # noqa: ARG002
              noise: Any = None) -> "_Adapted":
        return _Adapted(self.obj, self.active)


class UserClass:
    """A user's controller class named by ``module:Class`` or ``file.py:Class``: a fresh
    instance each run. Pickled as its name (a worker imports the class itself)."""

    kind = "user"
    coupling = None
    oracle = False

    def __init__(self, text: str) -> None:
        where, _, name = text.rpartition(":")
        # A file by its absolute path, so a worker started elsewhere finds it.
        self.text = f"{os.path.abspath(where)}:{name}" if where.endswith(".py") else text
        cls = load_class(self.text)
        self.name = text
        self.active = bool(getattr(cls, "active", True))
        self.source = f"python:{text}"

    def __reduce__(self) -> tuple:
        return (_unpickle, (self.text, self.name))

    def build(self, params: Any, *, speed_mps: float, dt: float, road: Any = None,  # noqa: ARG002
              noise: Any = None) -> "_Adapted":
        cls = load_class(self.text)
        given = {"params": params, "speed_mps": speed_mps, "dt": dt}
        try:
            sig = inspect.signature(cls)
            takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
            kwargs = {k: v for k, v in given.items() if takes_any or k in sig.parameters}
        except (TypeError, ValueError):  # a class without an inspectable signature
            kwargs = {}
        try:
            obj = cls(**kwargs)
        except Exception as exc:
            raise InputError("controller", show(self.text),
                             f"a class that {cls.__name__}({', '.join(kwargs)}) builds "
                             f"(it raised {type(exc).__name__}: {exc})") from exc
        _check_events(obj)
        return _Adapted(obj, self.active)


def _unpickle(text: str, name: str) -> UserClass:
    out = UserClass(text)
    out.name = name
    return out


def _check_events(obj: Any) -> None:
    # Checked before the run, not found after it: the events are read once the run is
    # over, when a failure would throw the whole run away.
    events = getattr(obj, "events", None)
    if events is not None and (isinstance(events, (str, bytes)) or not isinstance(events, Iterable)):
        raise InputError(f"controller {controller_name(obj)!r} events", show(events),
                         "None or an iterable of event dicts ({'t': seconds, 'event': name, ...})")


class _Adapted:
    """The engines' view of a user controller (defaults for what it lacks)."""

    def __init__(self, obj: Any, active: bool) -> None:
        self.obj = obj
        self.active = active
        self.tick = obj.tick
        # An error names the user's object as the compiled loop names it (the object its
        # tick is a method of), so both loops give the same message.
        self.name = controller_name(obj)

    @property
    def events(self) -> list[dict[str, Any]]:
        events = getattr(self.obj, "events", None)
        return [] if events is None else list(events)  # not `or []`: an array has no truth value

    @property
    def x_hat_log(self) -> Any:
        return getattr(self.obj, "x_hat_log", None)

    def reset(self) -> None:
        reset = getattr(self.obj, "reset", None)
        if callable(reset):
            reset()
