"""Content-keyed, atomic, resumable outputs of the pipeline's stages.

A stage (a sweep of trials, a training run, a figure's table) writes what it
produces into a :class:`Store`: the folder ``root/stage/key/``, where ``key``
is a hash of everything the output depends on -- the stage's configuration
(:func:`config_key`) and the source of the modules that compute it
(:func:`code_key`).  Change a parameter or the code and the key changes, so
the new run writes to a fresh folder: a stale result is never silently reused.

Every file is written to a temporary name in the same folder and moved into
place with :func:`os.replace`, so a reader sees either the whole file or none
of it, and an interrupted run leaves no half-written result behind: rerunning
picks up where it stopped.

This module imports only the standard library at import time (pandas and
numpy are imported when needed), so that :mod:`vfilc.core.parallel`'s worker
initialiser can run before numpy loads its BLAS.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import hashlib
import importlib
import io
import json
import os
import re
import shutil
import sys
import tempfile
import types
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any, BinaryIO

from vfilc.core.config import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = [
    "atomic_write",
    "KEY_LENGTH",
    "StoreError",
    "canonical_json",
    "config_key",
    "code_key",
    "STAGE_SOURCES",
    "stage_sources",
    "stage_code_key",
    "Store",
    "describe_reuse",
]

#: hex characters kept of a sha256 digest
KEY_LENGTH: int = 16
_MANIFEST = "manifest.json"
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TABLE_EXT = ".parquet"
_JSON_EXT = ".json"
_TMP_PREFIX = ".tmp-"


class StoreError(RuntimeError):
    """A stored result is missing, unreadable or does not belong to its folder."""


# --- keys ------------------------------------------------------------------


def _canonical(obj: Any, where: str) -> Any:
    """``obj`` as plain JSON data whose serialisation depends only on its value."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, enum.Enum):
        return {"__enum__": type(obj).__qualname__, "value": _canonical(obj.value, where)}
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        # repr is the shortest string that round-trips; it tells 1 from 1.0 and
        # 0.0 from -0.0 and spells nan/inf, none of which JSON numbers do.
        return {"__float__": repr(float(obj))}
    np = sys.modules.get("numpy")  # a numpy value can only exist if numpy is loaded
    if np is not None:
        if isinstance(obj, np.generic):
            return _canonical(obj.item(), where)
        if isinstance(obj, np.ndarray):
            return {
                "__ndarray__": str(obj.dtype),
                "shape": list(obj.shape),
                "data": _canonical(obj.tolist(), where),
            }
    if isinstance(obj, PurePath):
        return {"__path__": obj.as_posix()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = {
            f.name: _canonical(getattr(obj, f.name), f"{where}.{f.name}")
            for f in dataclasses.fields(obj)
        }
        return {"__dataclass__": type(obj).__qualname__, "fields": fields}
    if isinstance(obj, Mapping):
        if all(isinstance(k, str) for k in obj):
            return {k: _canonical(v, f"{where}[{k!r}]") for k, v in obj.items()}
        pairs = [
            [_canonical(k, f"{where} key {k!r}"), _canonical(v, f"{where}[{k!r}]")]
            for k, v in obj.items()
        ]
        pairs.sort(key=lambda kv: _dumps(kv[0]))
        return {"__mapping__": pairs}
    if isinstance(obj, (list, tuple)):
        # a tuple and a list of the same items are the same configuration
        return [_canonical(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, (set, frozenset)):
        items = [_canonical(v, f"{where} item") for v in obj]
        return {"__set__": sorted(items, key=_dumps)}
    raise ConfigError(
        f"config_key: cannot hash {where} of type {type(obj).__name__} ({obj!r}); use "
        "numbers, strings, bools, None, Paths, enums, dataclasses, mappings, sequences or sets"
    )


def _dumps(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def canonical_json(obj: Any) -> str:
    """The canonical JSON text that :func:`config_key` hashes.

    Mapping keys are sorted, floats are written with :func:`repr` (so ``1`` and
    ``1.0`` differ), tuples and lists are the same, sets are sorted, numpy
    scalars become Python numbers, dataclasses carry their class name.
    """
    return _dumps(_canonical(obj, "config"))


def config_key(obj: Any) -> str:
    """A stable key of a configuration: the first 16 hex digits of its sha256.

    The same value gives the same key in every process and run (Python's
    randomised :func:`hash` is never used); any change of a field changes it.
    """
    return hashlib.sha256(canonical_json(obj).encode("utf-8")).hexdigest()[:KEY_LENGTH]


def _module_source(module: types.ModuleType | str) -> tuple[str, bytes]:
    if isinstance(module, str):
        try:
            module = importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(f"code_key: cannot import module {module!r}: {exc}") from exc
    if not isinstance(module, types.ModuleType):
        raise ConfigError(
            f"code_key: expected a module or a module name, got {module!r} "
            f"({type(module).__name__})"
        )
    path = getattr(module, "__file__", None)
    if not path or not str(path).endswith(".py"):
        raise ConfigError(f"code_key: module {module.__name__} has no Python source file")
    return module.__name__, Path(path).read_bytes()


def code_key(*modules: types.ModuleType | str) -> str:
    """A key of the source text of ``modules`` (module objects or dotted names).

    The order of the arguments does not matter.  Results whose store key
    includes it are recomputed when any of those files changes.
    """
    if not modules:
        raise ConfigError("code_key: give at least one module")
    h = hashlib.sha256()
    for name, source in sorted(_module_source(m) for m in modules):
        h.update(name.encode("utf-8") + b"\0")
        h.update(hashlib.sha256(source).digest())
    return h.hexdigest()[:KEY_LENGTH]


#: the sources each stage's stored results depend on: whole layers of the package, single
#: modules of higher layers (paths under ``vfilc/``), and always the robot's and paper's assets
STAGE_SOURCES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "demos": (("core", "ilc", "sim"), ("runs/demos.py",)),
    "models": (("core", "learning"), ()),
    "trials": (("core", "ilc", "sim", "learning"), ("runs/experiment.py",)),
    "per_cycle": (("core", "ilc", "sim", "learning"), ("runs/experiment.py", "runs/beyond.py")),
    "budget": (("core", "ilc", "sim", "learning"), ("runs/experiment.py", "runs/budget.py")),
}
_PACKAGE_DIR = Path(__file__).resolve().parents[1]


def stage_sources(stage: str, root: Path | str | None = None) -> list[Path]:
    """The files whose text decides ``stage``'s results (:data:`STAGE_SOURCES`), under the
    package folder ``root`` (default: this package)."""
    if stage not in STAGE_SOURCES:
        raise ConfigError(f"stage: unknown stage {stage!r}; allowed: {sorted(STAGE_SOURCES)}")
    pkg = Path(root) if root is not None else _PACKAGE_DIR
    layers, modules = STAGE_SOURCES[stage]
    files = [f for layer in layers for f in (pkg / layer).rglob("*.py")]
    files += [pkg / m for m in modules]
    files += [f for f in (pkg / "assets").rglob("*") if f.is_file()]
    return sorted({f for f in files if "__pycache__" not in f.parts})


def stage_code_key(stage: str, root: Path | str | None = None) -> str:
    """One key over every source ``stage``'s results depend on: its whole layers, the
    modules above them that run it, and the assets.  A change to any of those files
    changes the key, so no stored result outlives the code that made it."""
    pkg = Path(root) if root is not None else _PACKAGE_DIR
    h = hashlib.sha256()
    for f in stage_sources(stage, pkg):
        h.update(f.relative_to(pkg).as_posix().encode("utf-8") + b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:KEY_LENGTH]


# --- atomic files ------------------------------------------------------------


def atomic_write(path: Path | str, write: Callable[[BinaryIO], object]) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a temporary file beside it, which is
    synced and moved into place with :func:`os.replace`, so a reader (or a rerun after an
    interruption) sees either the old file or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX + path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    atomic_write(path, lambda fh: fh.write(data))


def _check_name(value: object, name: str) -> str:
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise ConfigError(
            f"{name} must be a non-empty string of letters, digits, '.', '_' or '-' "
            f"(no path separators, not starting with '.'), got {value!r}"
        )
    return value


# --- the store ---------------------------------------------------------------


class Store:
    """The outputs of one stage for one key: the folder ``root/stage/key/``.

    ``manifest.json`` records the stage, the key, the configuration and the
    code key the outputs were made with, and when the folder was created.
    Tables are Parquet files, other results JSON files; both are written
    atomically.  ``regenerate`` is the command error messages suggest for
    rebuilding a damaged result.

    Use :meth:`for_config` to derive the key from a configuration and the
    modules that compute the stage.

    A ``readonly`` store only looks: it creates no folder and writes no manifest, an absent
    folder holds nothing (:meth:`has` is false, :meth:`names` empty), and saving or pruning
    raises :class:`StoreError`.  A manifest that is there is still checked.
    """

    def __init__(
        self,
        root: Path | str,
        stage: str,
        key: str,
        *,
        config: Any = None,
        code: str | None = None,
        regenerate: str = "make reproduce",
        readonly: bool = False,
    ) -> None:
        if not isinstance(root, (str, PurePath)):
            raise ConfigError(f"root must be a path, got {root!r}")
        self.root = Path(root)
        self.stage = _check_name(stage, "stage")
        self.key = _check_name(key, "key")
        if not isinstance(regenerate, str) or not regenerate:
            raise ConfigError(f"regenerate must be a non-empty command string, got {regenerate!r}")
        self.regenerate = regenerate
        self.path = self.root / self.stage / self.key
        self.config = config
        self.code = code
        self.readonly = bool(readonly)
        self._open_manifest()

    @classmethod
    def for_config(
        cls,
        root: Path | str,
        stage: str,
        config: Any,
        modules: Iterable[types.ModuleType | str] = (),
        *,
        regenerate: str = "make reproduce",
        code: str | None = None,
        readonly: bool = False,
    ) -> Store:
        """The store whose key hashes ``config`` and the source of ``modules``, or the given
        ``code`` key (:func:`stage_code_key`); ``readonly``: only look (see :class:`Store`)."""
        modules = tuple(modules)
        if code is not None and modules:
            raise ConfigError("Store.for_config: give modules or a code key, not both")
        if code is None:
            code = code_key(*modules) if modules else None
        key = config_key({"stage": stage, "config": config, "code": code})
        return cls(
            root, stage, key, config=config, code=code, regenerate=regenerate, readonly=readonly
        )

    # -- manifest --

    def _hint(self) -> str:
        return f"delete {self.path} and regenerate it with `{self.regenerate}`"

    def _open_manifest(self) -> None:
        manifest = self.path / _MANIFEST
        config = json.loads(canonical_json(self.config))
        if manifest.exists():
            try:
                data = json.loads(manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise StoreError(
                    f"{manifest}: unreadable or corrupt manifest ({exc}); {self._hint()}"
                ) from exc
            mismatch = [
                k
                for k, v in (("stage", self.stage), ("key", self.key))
                if not isinstance(data, dict) or data.get(k) != v
            ]
            if self.config is not None and data.get("config") != config:
                mismatch.append("config")
            if self.code is not None and data.get("code_key") != self.code:
                mismatch.append("code_key")
            if mismatch:
                raise StoreError(
                    f"{manifest}: {', '.join(mismatch)} do not match this store "
                    f"(stage {self.stage!r}, key {self.key!r}); {self._hint()}"
                )
            self.created_utc = str(data.get("created_utc", ""))
            return
        if self.readonly:  # nothing stored yet, and looking must not make the folder
            self.created_utc = ""
            return
        self.path.mkdir(parents=True, exist_ok=True)
        self.created_utc = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        data = {
            "stage": self.stage,
            "key": self.key,
            "config": config,
            "code_key": self.code,
            "created_utc": self.created_utc,
        }
        _atomic_write_bytes(manifest, (json.dumps(data, indent=2, sort_keys=True) + "\n").encode())

    def manifest(self) -> dict[str, Any]:
        """The parsed ``manifest.json``."""
        return json.loads((self.path / _MANIFEST).read_text(encoding="utf-8"))

    # -- files --

    def _file(self, name: str, ext: str) -> Path:
        return self.path / (_check_name(name, "name") + ext)

    def _writable(self, what: str) -> None:
        if self.readonly:
            raise StoreError(f"{self.path}: {what}: this store was opened read-only")

    def has(self, name: str) -> bool:
        """Whether a table or a JSON result called ``name`` is stored."""
        return self._file(name, _TABLE_EXT).exists() or self._file(name, _JSON_EXT).exists()

    def names(self) -> list[str]:
        """The names of the stored results, sorted (temporary files left out)."""
        out = set()
        if not self.path.is_dir():  # a read-only store of a stage never run
            return []
        for p in self.path.iterdir():
            if p.name.startswith(".") or p.name == _MANIFEST or not p.is_file():
                continue
            if p.suffix in (_TABLE_EXT, _JSON_EXT):
                out.add(p.stem)
        return sorted(out)

    def save_table(self, name: str, df: pd.DataFrame) -> Path:
        """Write ``df`` as ``name.parquet`` atomically; returns the file's path."""
        import pandas as pd

        if not isinstance(df, pd.DataFrame):
            raise ConfigError(f"save_table: {name!r} must be a pandas DataFrame, got {type(df)}")
        path = self._file(name, _TABLE_EXT)
        self._writable(f"save_table {name!r}")
        buf = io.BytesIO()
        df.to_parquet(buf)
        _atomic_write_bytes(path, buf.getvalue())
        return path

    def load_table(self, name: str) -> pd.DataFrame:
        """Read the table ``name``; a missing or damaged file raises :class:`StoreError`."""
        import pandas as pd

        path = self._file(name, _TABLE_EXT)
        if not path.exists():
            raise StoreError(
                f"{path}: no stored table {name!r}; regenerate with `{self.regenerate}`"
            )
        try:
            return pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises several kinds on a damaged file
            raise StoreError(
                f"{path}: unreadable or corrupt Parquet file ({type(exc).__name__}: {exc}); "
                f"delete it and regenerate with `{self.regenerate}`"
            ) from exc

    def save_json(self, name: str, data: Any) -> Path:
        """Write JSON-serialisable ``data`` as ``name.json`` atomically."""
        path = self._file(name, _JSON_EXT)
        self._writable(f"save_json {name!r}")
        try:
            text = json.dumps(data, indent=2, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"save_json: {name!r} is not JSON-serialisable: {exc}") from exc
        _atomic_write_bytes(path, (text + "\n").encode("utf-8"))
        return path

    def load_json(self, name: str) -> Any:
        """Read the JSON result ``name``; a missing or damaged file raises :class:`StoreError`."""
        path = self._file(name, _JSON_EXT)
        if not path.exists():
            raise StoreError(
                f"{path}: no stored result {name!r}; regenerate with `{self.regenerate}`"
            )
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StoreError(
                f"{path}: unreadable or corrupt JSON file ({type(exc).__name__}: {exc}); "
                f"delete it and regenerate with `{self.regenerate}`"
            ) from exc

    def save(self, name: str, result: Any) -> Path:
        """Store a DataFrame as a table, anything else as JSON."""
        import pandas as pd

        if isinstance(result, pd.DataFrame):
            return self.save_table(name, result)
        return self.save_json(name, result)

    def load(self, name: str) -> Any:
        """Load ``name`` whichever way it was stored."""
        if self._file(name, _TABLE_EXT).exists():
            return self.load_table(name)
        return self.load_json(name)

    def prune_others(self) -> list[Path]:
        """Delete the other keys' folders of this stage; returns what was removed.

        Only folders holding a manifest of this stage are touched.
        """
        self._writable("prune_others")
        removed = []
        for p in sorted((self.root / self.stage).iterdir()):
            if p == self.path or not p.is_dir():
                continue
            try:
                data = json.loads((p / _MANIFEST).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and data.get("stage") == self.stage:
                shutil.rmtree(p)
                removed.append(p)
        return removed

    def __repr__(self) -> str:
        return f"Store({str(self.path)!r})"


def describe_reuse(
    computed: int, reused: int, what: str, verb: str, seconds: float | None = None
) -> str:
    """One line on what a cached stage did: how many ``what`` it ``verb`` (in ``seconds``) and
    how many it reused from the cache, so that a rerun never reads as a fast computation.

    >>> describe_reuse(0, 6, "models", "trained", 4.2)
    'all 6 models reused from cache'
    >>> describe_reuse(2, 4, "models", "trained", 61.0)
    '2 models trained in 61 s, 4 reused from cache'
    """
    for name, n in (("computed", computed), ("reused", reused)):
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ConfigError(f"{name} must be an integer >= 0, got {n!r}")
    if computed == 0 and reused == 0:
        return f"no {what}"
    if computed == 0:
        return f"all {reused} {what} reused from cache"
    done = f"{computed} {what} {verb}" + (f" in {seconds:.0f} s" if seconds is not None else "")
    return done + (f", {reused} reused from cache" if reused else "")
