"""A record of every control step of every node, for benches and benchmarks: what the legs
really did on the nodes' own clocks, beside what the host asked of them.

Per node and step: the node's clock (s), its bus time (s, NaN before the first SYNC), its state,
the setpoint (m), the actuator's true extension (m) and how far its setpoint buffer reaches
(s). Kept in numpy blocks of 10 s, written with `save(path)` as one .npz (atomically)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.node import LinkNode

FIELDS = ("time", "bus_time", "state", "setpoint", "extension", "lead")
BLOCK = 10_000  # steps per block (10 s at 1 kHz)


class StepRecorder:
    """`sample(nodes)` after each control step of all nodes; `save(path)`."""

    def __init__(self, node_ids: Iterable[int]) -> None:
        self.node_ids = tuple(node_ids)
        self._blocks: list[np.ndarray] = []
        self._used = BLOCK

    def sample(self, nodes: Iterable[LinkNode]) -> None:
        if self._used == BLOCK:
            self._blocks.append(np.full((BLOCK, len(self.node_ids), len(FIELDS)), np.nan))
            self._used = 0
        row = self._blocks[-1][self._used]
        for i, node in enumerate(nodes):
            bus, lead = node.bus_time(), node.lead()
            row[i] = (
                node.time,
                np.nan if bus is None else bus,
                int(node.state),
                node.setpoint,
                node.leg.position,
                np.nan if lead is None else lead,
            )
        self._used += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """Each field as (steps, nodes)."""
        if not self._blocks:
            return {name: np.zeros((0, len(self.node_ids))) for name in FIELDS}
        data = np.concatenate(self._blocks[:-1] + [self._blocks[-1][: self._used]])
        return {name: data[:, :, k] for k, name in enumerate(FIELDS)}

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp.npz")
        fields: dict[str, Any] = {"node_ids": np.array(self.node_ids), **self.arrays()}
        np.savez(tmp, **fields)
        os.replace(tmp, path)
