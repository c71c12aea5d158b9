"""Rows of one entity's time series, kept until flushed to Rerun as one ``send_columns``.

Logging a state costs Rerun a chunk per call (``rr.log`` or ``send_columns``:
0.1-0.4 ms of the bridge's CPU each, whatever its size), and the bridge logs
the robot and gait states at 50 Hz of robot time, ten entities each: at
twice real time that was a fifth of a core. A :class:`ColumnBuffer` collects
the rows of one entity (its time on the ``sim_time`` timeline and the
components that change) and sends them all in one chunk; the recording holds
the same rows at the same times. What never changes (colours, radii) is
logged once, static, by the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr

from runtime.viz.blueprint import SIM_TIMELINE


class ColumnBuffer:
    """The buffered rows of one entity: :meth:`add` a time and its components, :meth:`flush`.

    Args:
        entity: Rerun entity path.
        columns: An archetype's ``columns`` classmethod (``rr.Scalars.columns``,
            ``rr.Points3D.columns``, ...), called with the stacked components.
        rows_per_time: Rows at each time (the robot's 26 frames, one transform a
            row, as a ``/tf`` message carries them); 1 for the rest.
        instances_per_row: Instances in each row (two feet boxes in one row).
        fixed: Components that are the same at every time, one entry per row and
            instance of one time (the frames' names): repeated at each time.
        prepare: Turns what was added into the components, for all buffered times
            at once (vectorised): called at :meth:`flush` with each added name
            stacked over the times ``[times, ...]``, it returns the components with
            ``rows_per_time * instances_per_row`` entries per time. Without it, what
            is added are the components themselves.
    """

    def __init__(self, entity: str, columns: Callable[..., Any], *, rows_per_time: int = 1,
                 instances_per_row: int = 1, fixed: Mapping[str, Sequence[Any]] | None = None,
                 prepare: Callable[..., dict[str, np.ndarray]] | None = None) -> None:
        """An empty buffer for ``entity``."""
        if rows_per_time < 1 or instances_per_row < 1:
            raise ValueError(f"rows_per_time and instances_per_row must be >= 1, got "
                             f"{rows_per_time}, {instances_per_row}")
        self.entity = entity
        self._columns = columns
        self.rows_per_time = rows_per_time
        self.instances_per_row = instances_per_row
        self._per_time = rows_per_time * instances_per_row  # instances at one time
        self._prepare = prepare
        self._fixed = {name: list(values) for name, values in (fixed or {}).items()}
        for name, values in self._fixed.items():
            if len(values) != self._per_time:
                raise ValueError(f"{entity}.{name}: {len(values)} fixed values, expected "
                                 f"{self._per_time}")
        self._times: list[float] = []  # [s] sim_time of each add
        self._rows: dict[str, list[np.ndarray]] = {}

    def __len__(self) -> int:
        """Times buffered (not yet sent)."""
        return len(self._times)

    def add(self, sim_time_s: float, **components: Any) -> None:
        """Buffer the components at ``sim_time_s``; each has one entry per instance.

        A scalar counts as one entry. With ``prepare``, the arguments are its inputs
        at this time, of any shape (the same at every time).

        Raises:
            ValueError: A component with another number of entries, or other names
                than the buffered ones.
        """
        if self._rows and components.keys() != self._rows.keys():
            raise ValueError(f"{self.entity}: components {sorted(components)}, "
                             f"buffered {sorted(self._rows)}")
        stacked = {}
        for name, value in components.items():
            array = np.asarray(value)
            if array.ndim == 0:
                array = array.reshape(1)
            if self._prepare is None and array.shape[0] != self._per_time:
                raise ValueError(f"{self.entity}.{name}: {array.shape[0]} entries at one time, "
                                 f"expected {self._per_time}")
            stacked[name] = array
        for name, array in stacked.items():
            self._rows.setdefault(name, []).append(array)
        self._times.append(float(sim_time_s))

    def flush(self, stream: rr.RecordingStream) -> int:
        """Send the buffered rows as one chunk; return how many times they covered."""
        count = len(self._times)
        if not count:
            return 0
        times = np.repeat(np.asarray(self._times, dtype=np.float64), self.rows_per_time)
        components: dict[str, Any] = {}
        if self._prepare is None:
            components.update({name: np.concatenate(arrays)
                               for name, arrays in self._rows.items()})
        else:
            components.update(self._prepare(**{name: np.stack(arrays)
                                               for name, arrays in self._rows.items()}))
        components.update({name: values * count for name, values in self._fixed.items()})
        self._times.clear()
        self._rows.clear()
        columns = self._columns(**components)
        if self.instances_per_row > 1:
            columns = columns.partition(np.full(count * self.rows_per_time,
                                                self.instances_per_row))
        stream.send_columns(self.entity, indexes=[rr.TimeColumn(SIM_TIMELINE, duration=times)],
                            columns=columns)
        return count
