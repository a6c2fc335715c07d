"""One sub-env's step as a fixed record, so a vector env's workers can share it through memory.

A :class:`StepRecord` is built once from the observation space and a sample ``info``: every
*numeric* leaf of the info (a ``bool``, ``int``, ``float``, numpy number or numeric array, at any
depth of nested dicts) gets a field of a numpy structured dtype, beside the observation, the
reward and the two end flags, and a mask field saying whether the sub-env's info held it. A
worker writes its sub-envs' rows in place; the process that steps the vector env copies the rows
once and reads every field as an array over the sub-envs. Nothing is pickled.

:meth:`StepRecord.gather` returns the info as Gymnasium's vector envs merge it
(``gymnasium.vector.VectorEnv._add_info``): ``info[key]`` an array over the sub-envs with the
dtype Gymnasium picks (``bool``, ``int64``, ``float64`` for Python scalars; the array's dtype
otherwise), ``info["_key"]`` the mask, nested dicts merged the same way. The other leaves
(strings, ``None``, the ``SensorFrame``) are :meth:`StepRecord.others`: a vector env passes them
on only when asked (they must be pickled across processes).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

Path = tuple[str, ...]
_MISSING = object()
_HEAD = ("obs", "reward", "terminated", "truncated")


def _numeric(value: Any) -> tuple[np.dtype, tuple[int, ...]] | None:
    """The (dtype, shape) Gymnasium's info merge gives ``value``, or None if it is not numeric."""
    kind = type(value)
    if kind in (bool, int, float) or issubclass(kind, np.number):
        return np.dtype(kind), ()
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return value.dtype, value.shape
    return None


def _leaves(info: Mapping[str, Any], prefix: Path = ()) -> list[tuple[Path, Any]]:
    out = []
    for key, value in info.items():
        if isinstance(value, dict):
            out += _leaves(value, (*prefix, key))
        else:
            out.append(((*prefix, key), value))
    return out


def _getter(path: Path):
    """A fast ``info -> info[path]`` (or ``_MISSING``) for one leaf: plain lookups to depth 2."""
    if len(path) == 1:
        (key,) = path
        return lambda info: info.get(key, _MISSING)
    if len(path) == 2:
        outer, key = path

        def get(info):
            node = info.get(outer)
            return node.get(key, _MISSING) if isinstance(node, Mapping) else _MISSING

        return get
    return lambda info: _get(info, path)


def _get(info: Mapping[str, Any], path: Path) -> Any:
    value: Any = info
    for key in path:
        if not isinstance(value, Mapping):
            return _MISSING
        value = value.get(key, _MISSING)
        if value is _MISSING:
            return _MISSING
    return value


class StepRecord:
    """The shared-memory layout of one sub-env's step: observation, reward, flags, numeric info.

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        The sub-env's observation space.
    info : dict
        A sample ``info`` of the sub-env (from ``reset``): its numeric leaves fix the fields.
    """

    def __init__(self, observation_space: spaces.Box, info: Mapping[str, Any]) -> None:
        if not isinstance(observation_space, spaces.Box):
            raise TypeError(f"observation_space: expected a Box, got {observation_space!r}")
        self.paths: list[Path] = []
        values: list[tuple] = []
        for path, value in _leaves(info):
            numeric = _numeric(value)
            if numeric is not None:
                values.append((f"v{len(self.paths)}", *numeric))
                self.paths.append(path)
        self.dtype = np.dtype(
            [
                ("obs", observation_space.dtype, observation_space.shape),
                ("reward", np.float64),
                ("terminated", np.bool_),
                ("truncated", np.bool_),
                ("present", np.bool_, (len(self.paths),)),  # which leaves the sub-env's info held
                *values,
            ]
        )
        self._derive()

    def _derive(self) -> None:
        self._paths = set(self.paths)
        self._stores, self._nodes = _compile(_plan(self.paths))
        self._getters = [_getter(path) for path in self.paths]

    def __getstate__(self) -> dict[str, Any]:
        # The getters are closures: a worker started by spawn or forkserver rebuilds them.
        return {"paths": self.paths, "dtype": self.dtype}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.paths, self.dtype = state["paths"], state["dtype"]
        self._derive()

    @property
    def itemsize(self) -> int:
        """Bytes of one sub-env's record."""
        return self.dtype.itemsize

    def view(self, buffer: Any, num_envs: int) -> np.ndarray:
        """The records of ``num_envs`` sub-envs laid over ``buffer`` (shared memory), (num_envs,)."""
        return np.frombuffer(buffer, dtype=np.uint8, count=num_envs * self.itemsize).view(self.dtype)

    def row(self, obs: np.ndarray, reward: float, terminated: bool, truncated: bool, info: Mapping) -> tuple:
        """The record of one step as a tuple, to assign to a row in one numpy call."""
        values = [get(info) for get in self._getters]
        present = [v is not _MISSING for v in values]
        if not all(present):
            values = [v if p else 0 for v, p in zip(values, present, strict=True)]
        return (obs, reward, terminated, truncated, present, *values)

    def write(self, records: np.ndarray, i: int, obs, reward, terminated, truncated, info) -> None:
        """Write one step of sub-env ``i`` into ``records`` (the shared rows)."""
        try:
            records[i] = self.row(obs, reward, terminated, truncated, info)
        except (TypeError, ValueError) as e:
            raise ValueError(
                f"info: sub-env {i} returned a value that does not fit the info's layout taken at "
                f"reset (a key changed type or shape): {e}"
            ) from None

    def others(self, info: Mapping[str, Any]) -> list[tuple[Path, Any]]:
        """The leaves of ``info`` that have no field (strings, None, objects such as a SensorFrame)."""
        return [(path, value) for path, value in _leaves(info) if path not in self._paths]

    def gather(self, snapshot: np.ndarray) -> dict[str, Any]:
        """The numeric info of every sub-env in ``snapshot`` (a copy of the rows), merged as Gymnasium does.

        A key no sub-env reported this step is left out, as in Gymnasium's merge.
        """
        present = snapshot["present"]
        if present.all():  # the usual case: every sub-env reported every leaf
            return self.views(snapshot)
        reported = present.any(axis=0).tolist()
        info: dict[str, Any] = {}
        for k, path in enumerate(self.paths):
            if reported[k]:
                _put(info, path, snapshot[f"v{k}"], present[:, k])
        return info

    def views(self, snapshot: np.ndarray) -> dict[str, Any]:
        """:meth:`gather`'s info when every sub-env reported every leaf: views into ``snapshot``.

        It reads no value of ``snapshot``, so a vector env builds it while the rows are still
        being written, and copies them in after (then checks ``present``).
        """
        # Every mask is all True: they share one read-only array (one allocation).
        everywhere = np.ones(len(snapshot), dtype=np.bool_)
        everywhere.flags.writeable = False
        nodes: list[dict[str, Any]] = [{} for _ in range(self._nodes)]
        for node, key, mask_key, field, child in self._stores:
            nodes[node][key] = snapshot[field] if child is None else nodes[child]
            nodes[node][mask_key] = everywhere
        return nodes[0]


def _plan(paths: list[Path]) -> dict[str, Any]:
    """The nested dict of leaf fields that ``gather`` fills (nested keys get an ``_key`` mask)."""
    plan: dict[str, Any] = {}
    for k, path in enumerate(paths):
        node = plan
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = f"v{k}"
    return plan


def _compile(plan: dict[str, Any]) -> tuple[list[tuple], int]:
    """``plan`` as a flat list of stores, for :meth:`StepRecord.gather` to fill without recursion.

    Each store is ``(node, key, "_key", field, child)``: ``nodes[node][key]`` gets the snapshot's
    ``field`` or, for a nested dict, ``nodes[child]``; in ``plan``'s order (node 0 is the info).
    Returns the stores and the number of nodes.
    """
    stores: list[tuple] = []
    count = 1

    def visit(tree: dict[str, Any], node: int) -> None:
        nonlocal count
        for key, value in tree.items():
            if isinstance(value, dict):
                child, count = count, count + 1
                stores.append((node, key, f"_{key}", None, child))
                visit(value, child)
            else:
                stores.append((node, key, f"_{key}", value, None))

    visit(plan, 0)
    return stores, count


def _put(info: dict[str, Any], path: Path, value: Any, mask: np.ndarray) -> None:
    """Set ``info[path]`` and its mask ``_key`` at every level, as Gymnasium's nested merge does."""
    node = info
    for key in path[:-1]:
        outer = node.get(f"_{key}")
        node[f"_{key}"] = mask.copy() if outer is None else outer | mask
        node = node.setdefault(key, {})
    node[path[-1]] = value
    node[f"_{path[-1]}"] = mask


def merge_others(info: dict[str, Any], others: list[list[tuple[Path, Any]] | None], num_envs: int) -> None:
    """Add the non-numeric leaves of each sub-env (None: that sub-env did not report) to ``info``."""
    for i, leaves in enumerate(others):
        for path, value in leaves or ():
            node = info
            for key in path[:-1]:
                mask = node.get(f"_{key}")
                if mask is None or not mask[i]:
                    # A new mask, or a copy: the masks gathered may share one read-only array.
                    mask = np.zeros(num_envs, dtype=np.bool_) if mask is None else mask.copy()
                    mask[i] = True
                    node[f"_{key}"] = mask
                node = node.setdefault(key, {})
            array = node.get(path[-1])
            if array is None:
                array = node[path[-1]] = np.full(num_envs, None, dtype=object)
                node[f"_{path[-1]}"] = np.zeros(num_envs, dtype=np.bool_)
            array[i] = value
            node[f"_{path[-1]}"][i] = True


__all__ = ["StepRecord", "merge_others"]
