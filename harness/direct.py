"""Rigs on the synchronous in-process CAN bus (stewart_common.directbus): six lockstep firmware nodes
and the host's LinkManager, every frame handed over inside `send` (no receive thread), so no
thread timing can change a result; and one node alone, driven frame by frame."""

from __future__ import annotations

import can

from firmware_sim import FirmwareRuntime
from host.sim.rig import SimulatedRig
from protocol import Command, E2ESender, default_codec
from protocol.frames import wire_time

CODEC = default_codec()
#: The node a LoneNode hosts.
NODE = 3


class DirectRig(SimulatedRig):
    """The simulated rig's six lockstep nodes with the host's LinkManager on it (`manager`),
    no true geometry: for the fault matrix and the soak, which inject on `host_bus`."""

    def __init__(self, seed: int = 0, firmware_config=None, engine: str = "python") -> None:
        super().__init__(None, seed, firmware_config, engine=engine)
        self.manager = self.link()

    def dropped(self) -> int:
        """Frames refused so far: by the nodes (codec, alive counter) and by the host."""
        return (
            sum(node.counters["dropped"] for node in self.firmware.nodes.values())
            + self.manager.receiver.dropped
        )

    def close(self) -> None:
        super().close()  # shut every end first: the manager's receive thread then ends at once
        self.manager.close()


class _Sink:
    """A bus that keeps nothing: what the node sends is not under test here."""

    channel_info = "sink"

    def send(self, msg, timeout=None) -> None:
        pass


class LoneNode:
    """One firmware node (id NODE) in lockstep on a bus that keeps nothing, driven frame by frame
    like the host would (fuzzing, parameter-write tests); `frame(kind, ...)` encodes as a host
    does (alive counters included)."""

    def __init__(self, enabled: bool) -> None:
        self.runtime = FirmwareRuntime(_Sink(), node_ids=(NODE,), clock="lockstep")
        self.node = self.runtime.nodes[NODE]
        self.sender = E2ESender(CODEC)
        self.runtime.advance(200)  # boot (staggered by node id)
        self.heartbeat()
        self.sync()
        if enabled:
            self.deliver(self.frame("command", NODE, command=Command.ENABLE, sequence=1))
            self.sync()

    def frame(self, kind: str, node: int | None = None, **signals) -> can.Message:
        return self.sender.encode(kind, node, **signals)

    def deliver(self, msg: can.Message) -> None:
        self.runtime.on_message_received(msg)

    def heartbeat(self) -> None:
        self.deliver(self.frame("host_heartbeat", version=CODEC.version))

    def sync(self) -> None:
        """A SYNC at the node's own bus time (its clock is unchanged, one SYNC period passes)."""
        now = self.node.bus_time()
        self.deliver(self.frame("sync", time=wire_time(self.node.time if now is None else now)))
