"""Read a ``torch.save`` file written by other code without running any of its pickled code.

Released agents of the SA-PPO / ATLA family are ``torch.save`` dicts that also pickle the
authors' own objects (environment wrappers, observation filters, gym spaces). Unpickling them
normally imports the authors' modules and calls whatever the pickle names. Here a restricted
unpickler is handed to :func:`torch.load` (both torch's zip format and the legacy pre-1.6 format
go through it):

- tensors and their storages, ``collections.OrderedDict`` and the numpy array/dtype/scalar
  constructors are rebuilt (the same set ``torch.load(weights_only=True)`` allows, plus numpy);
- classes and functions of the modules in ``inert_modules`` (for the released agents: the
  authors' ``policy_gradients`` package, ``gym`` and ``mujoco_py``, numpy's random-state
  constructors) become :class:`InertRecord` objects that only store what the pickle gives them:
  nothing of those modules is imported or run;
- any other global is refused with :class:`UnsafePickleError` naming the file and the global.
"""

from __future__ import annotations

import collections
import io
import pickle
import types
from pathlib import Path
from typing import Any

import torch

__all__ = ["InertRecord", "UnsafePickleError", "safe_torch_load", "record_class",
           "record_state"]

#: globals rebuilt for real: ``(module, name)`` (numpy's pickles name ``numpy.core`` before 2.0)
_ALLOWED: frozenset[tuple[str, str]] = frozenset({
    ("collections", "OrderedDict"),
    ("_codecs", "encode"),
    ("torch._utils", "_rebuild_tensor_v2"),
    ("torch._utils", "_rebuild_parameter"),
    ("torch", "Size"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
})


class UnsafePickleError(ValueError):
    """A pickle names a global that is neither rebuilt nor replaced by an inert record."""

    def __init__(self, path: str | Path, module: str, name: str) -> None:
        self.path, self.module, self.name = Path(path), module, name
        super().__init__(f"{self.path}: refused to load: the file's pickle calls {module}.{name}, "
                         "which is not a tensor, a plain container or a class of the released "
                         "agents' code; nothing of it was run")


class InertRecord:
    """What a pickled object of a foreign class becomes: its constructor arguments and its state.

    ``record_class(obj)`` is ``"module.Name"`` of the original class; ``obj._args`` the positional
    arguments the pickle passed; ``obj._state`` what it passed to ``__setstate__`` (usually the
    original ``__dict__``), or None.
    """

    _qualified = "InertRecord"

    def __new__(cls, *args: Any, **kwargs: Any) -> InertRecord:
        self = super().__new__(cls)
        object.__setattr__(self, "_args", args)
        object.__setattr__(self, "_state", None)
        return self

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        object.__setattr__(self, "_state", state)

    def __repr__(self) -> str:
        return f"<inert {self._qualified}>"


def record_class(obj: Any) -> str | None:
    """``"module.Name"`` of the class an :class:`InertRecord` stands for; None for other objects."""
    return obj._qualified if isinstance(obj, InertRecord) else None


def record_state(obj: Any) -> dict[str, Any]:
    """The pickled ``__dict__`` of an :class:`InertRecord` (``{}`` when it has none)."""
    st = getattr(obj, "_state", None)
    if isinstance(st, tuple) and st and isinstance(st[0], dict):  # (dict, slots)
        st = st[0]
    return st if isinstance(st, dict) else {}


def _inert_class(module: str, name: str, cache: dict[tuple[str, str], type]) -> type:
    key = (module, name)
    if key not in cache:
        cache[key] = type(name, (InertRecord,), {"_qualified": f"{module}.{name}",
                                                 "__module__": "samdp.deep.agents.safe_unpickle"})
    return cache[key]


def _pickle_module(path: Path, inert_modules: tuple[str, ...]) -> types.ModuleType:
    """A stand-in for the ``pickle`` module whose ``Unpickler`` and ``load`` are restricted."""
    cache: dict[tuple[str, str], type] = {}

    class RestrictedUnpickler(pickle.Unpickler):
        def find_class(self, module: str, name: str) -> Any:
            if (module, name) in _ALLOWED:
                if module == "numpy.core.multiarray":  # numpy >= 2 moved it
                    module = "numpy._core.multiarray"
                if module == "collections":
                    return collections.OrderedDict
                return super().find_class(module, name)
            if any(module == m or module.startswith(m + ".") for m in inert_modules):
                return _inert_class(module, name, cache)
            if module == "copyreg" and name == "_reconstructor":
                return _reconstructor
            raise UnsafePickleError(path, module, name)

    def _reconstructor(cls: Any, base: Any, state: Any) -> Any:
        if not (isinstance(cls, type) and issubclass(cls, InertRecord)):
            raise UnsafePickleError(path, "copyreg", f"_reconstructor({cls!r})")
        return cls.__new__(cls)

    def load(file: Any, **kwargs: Any) -> Any:
        return RestrictedUnpickler(file, **kwargs).load()

    mod = types.ModuleType("samdp_restricted_pickle")
    mod.Unpickler = RestrictedUnpickler  # type: ignore[attr-defined]
    mod.load = load  # type: ignore[attr-defined]
    return mod


def safe_torch_load(path: str | Path, inert_modules: tuple[str, ...]) -> Any:
    """:func:`torch.load` of ``path`` (zip or legacy format) on the CPU, with the restricted
    unpickler of this module; the classes of ``inert_modules`` (module names, prefixes included)
    become :class:`InertRecord` objects.

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    UnsafePickleError
        The pickle names a global outside the allowed set and ``inert_modules``.
    ValueError
        The file is not a ``torch.save`` file (names the file).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no file at {p}")
    data = p.read_bytes()
    try:
        return torch.load(io.BytesIO(data), map_location="cpu",
                          pickle_module=_pickle_module(p, tuple(inert_modules)),
                          weights_only=False)
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, RuntimeError, EOFError, KeyError, AttributeError,
            TypeError) as e:
        raise ValueError(f"{p}: not a torch.save file that can be read "
                         f"({type(e).__name__}: {e})") from e
