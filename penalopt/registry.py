"""Named registries of mechanisms and optimisers, and loading of plug-ins.

A study names what it uses (``mechanism: {name: hunt}``, ``optimizer: {name: ga}``).
A name resolves, in this order, to

1. a class built into penalopt (``BUILT_IN``: names and ``module:attribute`` strings, the
   module imported only when the name is first used, so that listing names, completing
   them in a shell or checking a study file's schema never loads numba or scipy), or one
   registered under it at run time (``@OPTIMIZERS.register``);
2. a ``module:attribute`` reference to an importable class (``my_pkg.linkages:FiveBar``);
3. a class defined in a Python file named beside it (``file: mechanisms/five_bar.py``,
   relative to the study file), the attribute being ``name``;
4. an installed package's entry point in the registry's group
   (``[project.entry-points."penalopt.mechanisms"] five_bar = "my_pkg:FiveBar"``).

A registry refuses a name given twice (as nevergrad's does), so a plug-in cannot
silently replace a shipped class. Loading problems are PluginError, a user error:
the CLI turns them into one line.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import Callable

from .errors import PenaloptError


# The built-in classes of each registry (by its entry-point group): name → "module:attribute".
BUILT_IN: dict[str, dict[str, str]] = {
    "penalopt.mechanisms": {
        "delta": "penalopt.mechanisms.delta:Delta",
        "ejector": "penalopt.mechanisms.ejector:PlanarEjector",
        "hunt": "penalopt.mechanisms.hunt:HuntPlatform",
        "planar": "penalopt.mechanisms.planar:PlanarLinkage",
        "gough-stewart": "penalopt.mechanisms.gough_stewart:GoughStewart",
        "hunt-workspace": "penalopt.mechanisms.hunt_workspace:HuntWorkspace",
        "rpr3": "penalopt.mechanisms.rpr3:RPR3",
    },
    "penalopt.optimizers": {
        "simplex": "penalopt.optimizers.simplex:Simplex",
        "ga": "penalopt.optimizers.genetic:Genetic",
        "es": "penalopt.optimizers.evolution:Evolution",
        "cma": "penalopt.optimizers.cmaes:CMA",
        "de": "penalopt.optimizers.differential:DifferentialEvolution",
        "lbfgsb": "penalopt.optimizers.lbfgsb:LBFGSB",
        "bfgs": "penalopt.optimizers.bfgs:BFGS",
        "nsga2": "penalopt.optimizers.nsga2:NSGA2",
        "smsemoa": "penalopt.optimizers.smsemoa:SMSEMOA",
    },
}


def installed(group: str) -> dict[str, metadata.EntryPoint]:
    """The installed packages' plug-ins of an entry-point group, by name (none is imported)."""
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def names(group: str) -> dict[str, str]:
    """Every name a study can use without a file: built-in and installed plug-ins (name → origin),
    importing none of them (what shell completion offers)."""
    out = dict.fromkeys(BUILT_IN.get(group, {}), "penalopt")
    for name, ep in installed(group).items():
        out.setdefault(name, f"entry point {ep.value}")
    return out


class PluginError(PenaloptError):
    """A plug-in cannot be found, imported, or does not offer what its registry needs.

    ``in_file`` is True where the fault is the plug-in file itself (missing, or failing
    to import), so that the study's ``file`` field is named rather than ``name``.
    """

    def __init__(self, message: str, *, in_file: bool = False):
        super().__init__(message)
        self.in_file = in_file


class Registry(Mapping[str, type]):
    """Name → class, with plug-in references resolved on demand.

    ``check(cls)`` returns a list of problems (empty when the class is usable); it is
    run on every plug-in before it is used.
    """

    def __init__(self, kind: str, group: str, check: Callable[[type], list[str]] | None = None):
        self.kind = kind
        self.group = group
        self._check = check
        self._classes: dict[str, type] = {}
        self._declared = dict(BUILT_IN.get(group, {}))  # built-in name → "module:attribute", imported on first use
        self._given: dict[str, type] = {}  # classes handed to the Python API directly, by reference

    # -- the mapping of built-in (registered or declared) classes --------------------------
    def __getitem__(self, name: str) -> type:
        if name not in self._classes and name in self._declared:
            return self._load_declared(name)
        return self._classes[name]

    def __iter__(self) -> Iterator[str]:
        return iter({**dict.fromkeys(self._declared), **dict.fromkeys(self._classes)})

    def __len__(self) -> int:
        return len(self._declared.keys() | self._classes.keys())

    def __contains__(self, name: object) -> bool:  # without importing a declared module
        return name in self._classes or name in self._declared

    def _load_declared(self, name: str) -> type:
        module, _, attr = self._declared[name].partition(":")
        cls = getattr(importlib.import_module(module), attr)  # a built-in: its import errors are bugs, not user errors
        if getattr(cls, "name", None) != name:
            raise ValueError(f"{self._declared[name]} is declared as {self.kind} {name!r} "
                             f"but is named {getattr(cls, 'name', None)!r}")
        problems = self._check(cls) if self._check else []
        if problems:  # a built-in class that fails its registry's check is a bug of penalopt
            raise TypeError(f"built-in {self.kind} {name!r} ({self._declared[name]}): " + "; ".join(problems))
        self._classes.setdefault(name, cls)  # importing the module may have registered it already
        return self._classes[name]

    def register(self, cls: type) -> type:
        """Class decorator: add ``cls`` under its ``name`` attribute; a name is taken once
        (a declared name by the very class it was declared as)."""
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{cls!r} has no name to register under")
        declared = self._declared.get(name)
        if name in self._classes or (declared is not None and declared != f"{cls.__module__}:{cls.__qualname__}"):
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._classes[name] = cls
        return cls

    def reference(self, cls: type) -> str:
        """The name a study file uses for ``cls``: its registered name, else module:qualname.

        A class handed to the Python API (``penalopt.minimize(mechanism=MyClass, …)``) is
        remembered under that reference, so that it resolves in this process even where
        it could not be imported again (defined in a notebook or inside a function).
        """
        name = getattr(cls, "name", None)
        if isinstance(name, str) and name in self and self[name] is cls:
            return name
        problems = self._check(cls) if self._check else []
        if problems:
            raise PluginError(f"{cls.__module__}.{cls.__qualname__} is not a usable {self.kind}: " + "; ".join(problems))
        ref = f"{cls.__module__}:{cls.__qualname__}"
        self._given[ref] = cls
        return ref

    # -- plug-ins ---------------------------------------------------------------------------
    def entry_points(self) -> dict[str, metadata.EntryPoint]:
        return installed(self.group)

    def available(self) -> dict[str, str]:
        """Every name a study can use without a file: built-in, registered and installed plug-ins (name → origin)."""
        return {**dict.fromkeys(self, "penalopt"), **{k: v for k, v in names(self.group).items() if k not in self}}

    def resolve(self, name: str, *, file: str | Path | None = None, base_dir: str | Path | None = None) -> type:
        """The class a study means by ``name`` (and ``file``); PluginError if there is none."""
        if not isinstance(name, str) or not name:
            raise PluginError(f"a {self.kind} name must be a non-empty string")
        if file is not None:
            cls = _load_from_file(Path(file), name, base_dir)
        elif name in self:
            return self[name]
        elif name in self._given:
            return self._given[name]
        elif ":" in name:
            cls = _load_reference(name)
        else:
            eps = self.entry_points()
            if name not in eps:
                raise PluginError(f"unknown {self.kind} {name!r}{suggest(name, self.available())}; "
                                  f"available: {', '.join(sorted(self.available()))} "
                                  f"(or module:Class, or a file)")
            try:
                cls = eps[name].load()
            except Exception as exc:  # any import failure of a third-party package is the user's to fix
                raise PluginError(f"entry point {name!r} ({eps[name].value}) cannot be loaded: "
                                  f"{type(exc).__name__}: {exc}") from None
        if not isinstance(cls, type):
            raise PluginError(f"{name!r} is a {type(cls).__name__}, not a class")
        problems = self._check(cls) if self._check else []
        if problems:
            raise PluginError(f"{cls.__module__}.{cls.__qualname__} is not a usable {self.kind}: " + "; ".join(problems))
        return cls


def suggest(word: str, choices) -> str:
    import difflib

    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _load_reference(ref: str) -> object:
    module_name, _, attr = ref.partition(":")
    if not module_name or not attr:
        raise PluginError(f"{ref!r}: a plug-in reference reads module:attribute")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PluginError(f"cannot import module {module_name!r} ({exc})") from None
    except Exception as exc:
        raise PluginError(f"importing module {module_name!r} failed: {type(exc).__name__}: {exc}") from None
    return _attribute(module, attr, module_name)


def _attribute(module, attr: str, where: str) -> object:
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"{where} has no attribute {attr!r}") from None
    return obj


def import_roots(cls: type) -> tuple[str, ...]:
    """The sys.path folders another process needs to import ``cls``'s module as this one did.

    The folder holding the top-level package (or module) the class comes from, found from
    its spec: nothing for penalopt's own classes, built-in modules, or a plug-in file (loaded
    by its path, not through sys.path).
    """
    top = cls.__module__.partition(".")[0]
    spec = getattr(sys.modules.get(top), "__spec__", None)
    if top == "penalopt" or top.startswith("penalopt_plugin_") or spec is None:
        return ()
    if spec.submodule_search_locations:  # a package (a namespace package may span folders)
        folders = [Path(location).parent for location in spec.submodule_search_locations]
    elif spec.has_location and spec.origin:
        folders = [Path(spec.origin).parent]
    else:
        return ()
    return tuple(dict.fromkeys(str(folder.absolute()) for folder in folders))


def plugin_path(file: str | Path, base_dir: str | Path | None) -> Path:
    """A plug-in file's path: as given if absolute, else relative to the study file's folder."""
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return path.resolve()


def _load_from_file(file: Path, attr: str, base_dir: str | Path | None) -> object:
    path = plugin_path(file, base_dir)
    if not path.is_file():
        raise PluginError(f"plug-in file {path.name!r} not found (looked for {file} "
                          f"relative to the study file)", in_file=True)
    # one module per file, named after its path, so that workers (spawned processes
    # that rebuild the study) and pickles of its objects find the same module again
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:12]
    module_name = f"penalopt_plugin_{path.stem}_{digest}"
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, path)
        if spec is None or spec.loader is None:
            raise PluginError(f"{path.name}: not a Python file", in_file=True)
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[module_name]
            raise PluginError(f"{path.name} failed to import: {type(exc).__name__}: {exc}", in_file=True) from None
    return _attribute(module, attr, path.name)
