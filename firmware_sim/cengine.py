"""The C engine: the nodes' logic run by the C firmware (firmware/), built for the host as a
shared library and called through ctypes; the boards (actuator and encoder models, injected
faults), the bus and the clocks stay in Python (firmware_sim/node.py, runtime.py).

    FirmwareRuntime(bus, engine="c")      # or firmware_sim --engine c, stewart-host sim --engine c

The library is built with `make -C firmware` (any C11 compiler, `cc`); it is looked for in
$STEWART_LINK_LIBRARY, else in firmware/build/host/ of the source tree firmware_sim runs from
(an editable install, a checkout). Missing, or built from another firmware_sim's config
layout: a JobError naming it and how to build it.

One call steps every board of a runtime (`step`); a broadcast frame no board injects a fault
into is one call for all. The library holds its nodes in a static pool of slots (no heap);
each CNode takes one for its life. Its calls are one at a time (a lock per library: runtimes
in several threads share it), and the frames a call leaves are sent after it.
"""

from __future__ import annotations

import ctypes
import gc
import os
import threading
import weakref
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, cast

import can

from firmware_sim.cgen import CHOICES, config_fields, layout
from firmware_sim.config import ACTUATORS, SECTIONS, FirmwareConfig
from firmware_sim.logic import COUNTERS, Hal, log_fault, log_state_change
from protocol import Codec, Fault, Frame, NodeState
from stewart_common.errors import JobError

if TYPE_CHECKING:  # node.py imports this module
    from firmware_sim.node import LinkNode

LIBRARY_VARIABLE = "STEWART_LINK_LIBRARY"
SOURCE_BUILD = Path(__file__).resolve().parents[1] / "firmware" / "build" / "host"
LIBRARY = "libstewart_link.so"
SLOTS = 64  # firmware/host/link_host.h LINK_HOST_SLOTS
OUTBOX = 256  # LINK_HOST_OUTBOX
ENCODER_OK, FROZEN = 0x01, 0x02  # LINK_HOST_ENCODER_OK, LINK_HOST_FROZEN
STATE_NOTE, FAULT_NOTE = 0xFFFF, 0xFFFE  # LINK_HOST_STATE, LINK_HOST_FAULT: for the log
#: frame flags (firmware/src/node.h LINK_FRAME_*)
EXTENDED, REMOTE, ERROR, FD = 0x01, 0x02, 0x04, 0x08
#: the C types of firmware_sim.cgen.C_TYPES
_CTYPES = {"choice": ctypes.c_uint8, "count": ctypes.c_int32, "real": ctypes.c_double}


def library_path() -> Path:
    """Where the C engine's library is: $STEWART_LINK_LIBRARY, else the source tree's build."""
    named = os.environ.get(LIBRARY_VARIABLE)
    return Path(named) if named else SOURCE_BUILD / LIBRARY


def _section_type(section: str) -> type[ctypes.Structure]:
    fields = [
        (key.split(".")[1], _CTYPES[kind]) for key, kind in config_fields() if key.startswith(section + ".")
    ]
    return type(f"link_config_{section}", (ctypes.Structure,), {"_fields_": fields})


class ConfigStruct(ctypes.Structure):
    """struct link_config (firmware/src/link_config.h), laid out from the same field list."""

    _fields_ = [("actuator", ctypes.c_uint8), *((name, _section_type(name)) for name in SECTIONS)]


def to_struct(config: FirmwareConfig) -> ConfigStruct:
    """The C configuration of a FirmwareConfig."""
    struct = ConfigStruct()
    for key, kind in config_fields():
        section, _, field = key.rpartition(".")
        value = getattr(getattr(config, section), field) if section else getattr(config, field)
        target = getattr(struct, section) if section else struct
        setattr(target, field, CHOICES[key].index(value) if kind == "choice" else value)
    return struct


def from_struct(struct: ConfigStruct) -> FirmwareConfig:
    """The FirmwareConfig of a C configuration."""
    sections: dict[str, dict] = {name: {} for name in SECTIONS}
    actuator = ACTUATORS[struct.actuator]
    for key, kind in config_fields():
        section, _, field = key.rpartition(".")
        if section:
            value = getattr(getattr(struct, section), field)
            sections[section][field] = CHOICES[key][value] if kind == "choice" else value
    return FirmwareConfig(
        actuator=actuator, **{name: SECTIONS[name](**values) for name, values in sections.items()}
    )


class _Frame(ctypes.Structure):
    _fields_ = [
        ("slot", ctypes.c_int32),
        ("id", ctypes.c_uint16),
        ("len", ctypes.c_uint8),
        ("data", ctypes.c_uint8 * 8),
    ]


if TYPE_CHECKING:

    class _View(ctypes.Structure):
        """struct link_host_view's fields as ctypes reads them (the type itself is laid out when
        the library is loaded, `_view_type`: its real is the library's float or double)."""

        tick: int
        bus_time_us: int
        lead_us: int
        path_end_us: int
        measured: float
        setpoint: float
        setpoint_velocity: float
        setpoint_acceleration: float
        loop_velocity: float
        state: int
        clock_known: int
        faults: int
        counters: ctypes.Array[ctypes.c_uint32]
        config: ConfigStruct


def _view_type(real: type) -> type[_View]:
    fields: list[tuple[str, type]] = [
        (name, ctypes.c_int64) for name in ("tick", "bus_time_us", "lead_us", "path_end_us")
    ]
    fields += [
        (name, real) for name in ("measured", "setpoint", "setpoint_velocity", "setpoint_acceleration")
    ]
    fields += [
        ("loop_velocity", real),
        ("state", ctypes.c_uint8),
        ("clock_known", ctypes.c_uint8),
        ("faults", ctypes.c_uint16),
        ("counters", ctypes.c_uint32 * len(COUNTERS)),
        ("config", ConfigStruct),
    ]
    return type("link_host_view", (ctypes.Structure,), {"_fields_": fields})


_READER = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int32)


class _Library:
    """The loaded library, its call signatures and its slots."""

    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise JobError(f"C engine: {path}: library not found (build it with `make -C firmware`)")
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            raise JobError(f"C engine: {path}: cannot load: {exc}") from None
        lib.link_host_layout.restype = ctypes.c_uint32
        if lib.link_host_layout() != layout():
            raise JobError(
                f"C engine: {path}: built for another firmware_sim configuration layout "
                "(rebuild it with `make -C firmware`)"
            )
        self.real = ctypes.c_double if lib.link_host_real_size() == 8 else ctypes.c_float
        self.view_type = _view_type(self.real)
        slots, i32, u8 = ctypes.POINTER(ctypes.c_int32), ctypes.c_int32, ctypes.c_uint8
        for name, arguments in {
            "link_host_init": (i32, u8, ctypes.POINTER(ConfigStruct), ctypes.POINTER(i32)),
            "link_host_frame": (slots, i32, ctypes.c_uint32, u8, u8, ctypes.c_char_p, ctypes.c_int64),
            "link_host_step": (
                slots,
                i32,
                slots,
                ctypes.POINTER(u8),
                ctypes.POINTER(self.real),
                ctypes.POINTER(u8),
            ),
            "link_host_step_held": (slots, i32, slots, ctypes.POINTER(u8), i32, ctypes.POINTER(u8)),
            "link_host_foreign": (i32,),
            "link_host_internal_error": (i32,),
            "link_host_reboot": (i32,),
        }.items():
            function = getattr(lib, name)
            function.argtypes, function.restype = arguments, i32
        lib.link_host_deferrable_steps.argtypes = (slots, i32, ctypes.c_int64)
        lib.link_host_deferrable_steps.restype = ctypes.c_int64
        lib.link_host_view.argtypes = (i32, ctypes.POINTER(self.view_type))
        lib.link_host_outbox.restype = ctypes.POINTER(_Frame * OUTBOX)
        self.outbox = lib.link_host_outbox().contents
        self.lib = lib
        self.path = path
        self.lock = threading.Lock()
        # slot -> the node in it; a node gone frees its slot
        self.nodes: weakref.WeakValueDictionary[int, CNode] = weakref.WeakValueDictionary()
        # between steps the C asks the node's board for its encoder (at power-on and at ENABLE)
        self._callbacks = (
            _READER(lambda slot: self.nodes[slot].hal.read_encoder()),
            _READER(lambda slot: int(self.nodes[slot].hal.encoder_ok)),
        )
        lib.link_host_callbacks(*self._callbacks)

    def take(self, node: CNode) -> int:
        """A free slot for `node`. A node and its board refer to each other, so the slots of a
        dropped runtime come back only when the cycle collector runs: run it before refusing."""
        free = self._free()
        if free is None:
            gc.collect()
            free = self._free()
        if free is None:
            raise JobError(f"C engine: all {SLOTS} node slots of {self.path.name} are in use")
        self.nodes[free] = node
        return free

    def _free(self) -> int | None:
        return next((slot for slot in range(SLOTS) if slot not in self.nodes), None)

    def run(self, function: Callable[..., int], *arguments: object) -> None:
        """Call the library (one call at a time: it has one outbox), then send what the call left
        in the outbox, each frame by its node's board, and log the state changes and faults
        noted in it as the Python engine logs them (after the lock: a send may come back)."""
        with self.lock:
            count = function(*arguments)
            if count > OUTBOX:
                raise RuntimeError(f"C engine: {count} frames in one call, more than the outbox's {OUTBOX}")
            left = [(frame.slot, frame.id, bytes(frame.data)[: frame.len]) for frame in self.outbox[:count]]
        for slot, ident, data in left:
            node = self.nodes[slot]
            if ident == STATE_NOTE:
                log_state_change(node.node_id, NodeState(data[0]), NodeState(data[1]))
            elif ident == FAULT_NOTE:
                tick = int.from_bytes(data[2:], "little")
                log_fault(node.node_id, int.from_bytes(data[:2], "little"), node.measured, tick * node.dt)
            else:
                node.hal.send(can.Message(arbitration_id=ident, is_extended_id=False, data=data))

    def ask(self, function: Callable[..., int], *arguments: object) -> int:
        """What a call that sends nothing returns (one call at a time)."""
        with self.lock:
            return function(*arguments)


_LIBRARIES: dict[Path, _Library] = {}


def _library(path: Path) -> _Library:
    path = path.resolve()
    if path not in _LIBRARIES:
        _LIBRARIES[path] = _Library(path)
    return _LIBRARIES[path]


def frame_arguments(msg: can.Message) -> tuple[int, int, int, bytes]:
    """(id, flags, dlc, data) of a python-can message for the C; a DLC that disagrees with the
    data (which the codec refuses as wrong_dlc) is passed as 255."""
    flags = (
        (EXTENDED if msg.is_extended_id else 0)
        | (REMOTE if msg.is_remote_frame else 0)
        | (ERROR if msg.is_error_frame else 0)
        | (FD if msg.is_fd else 0)
    )
    data = bytes(msg.data)
    return msg.arbitration_id, flags, len(data) if msg.dlc == len(data) else 255, data


class CNode:
    """One node's logic in the C library, with NodeLogic's interface (firmware_sim/logic.py)."""

    def __init__(
        self, library: _Library, node_id: int, config: FirmwareConfig, *, codec: Codec, hal: Hal
    ) -> None:
        self.node_id = node_id
        self.codec = codec
        self.hal = hal
        self.dt = config.timing.control_period
        self._library = library
        self._lib = library.lib
        self.slot = library.take(self)
        self._slots = (ctypes.c_int32 * 1)(self.slot)
        self._reading = (ctypes.c_int32 * 1)()
        self._flags = (ctypes.c_uint8 * 1)()
        self._drive = (library.real * 1)()
        self._hold = (ctypes.c_uint8 * 1)()
        self._view = library.view_type()
        broken = ctypes.c_int32()
        library.run(self._lib.link_host_init, self.slot, node_id, ctypes.byref(to_struct(config)), broken)
        if broken.value != -1:
            field = config_fields()[broken.value][0]
            raise JobError(f"C engine: node {node_id}: the firmware refuses the configuration's {field}")

    def _viewed(self) -> _View:
        self._library.ask(self._lib.link_host_view, self.slot, ctypes.byref(self._view))
        return self._view

    # -- what the board, the runtime and tests read ------------------------------------------

    @property
    def state(self) -> NodeState:
        return NodeState(self._viewed().state)

    @property
    def faults(self) -> Fault:
        return Fault(self._viewed().faults)

    @property
    def tick(self) -> int:
        return self._viewed().tick

    @property
    def time(self) -> float:
        """Time since power-on (s), counted in control steps."""
        return self._viewed().tick * self.dt

    @property
    def measured(self) -> float:
        return self._viewed().measured

    @property
    def setpoint(self) -> float:
        return self._viewed().setpoint

    @property
    def velocity(self) -> float:
        return self._viewed().loop_velocity

    @property
    def counters(self) -> Counter[str]:
        counts = self._viewed().counters
        return Counter({name: counts[i] for i, name in enumerate(COUNTERS) if counts[i]})

    @property
    def config(self) -> FirmwareConfig:
        return from_struct(self._viewed().config)

    @property
    def path_end(self) -> float:
        return self._viewed().path_end_us * 1e-6

    def bus_time(self) -> float | None:
        view = self._viewed()
        return view.bus_time_us * 1e-6 if view.clock_known else None

    def lead(self) -> float | None:
        view = self._viewed()
        return view.lead_us * 1e-6 if view.clock_known else None

    # -- the runtime's calls -----------------------------------------------------------------

    def handle(self, msg: can.Message, kind: str, frame: Frame | None = None, since: int = 0) -> None:
        """A received frame (`kind` and `frame` are the runtime's; the C decodes it itself)."""
        self._library.run(self._lib.link_host_frame, self._slots, 1, *frame_arguments(msg), since)

    def step(self) -> float | None:
        """One control period: the drive command, or None to hold."""
        self._reading[0] = self.hal.read_encoder()
        self._flags[0] = ENCODER_OK if self.hal.encoder_ok else 0
        self._library.run(
            self._lib.link_host_step, self._slots, 1, self._reading, self._flags, self._drive, self._hold
        )
        return None if self._hold[0] else self._drive[0]

    def stall(self) -> None:
        self._flags[0] = FROZEN
        self._library.run(
            self._lib.link_host_step, self._slots, 1, self._reading, self._flags, self._drive, self._hold
        )

    def deferrable_steps(self) -> int:
        return self._library.ask(self._lib.link_host_deferrable_steps, self._slots, 1, 1 << 62)

    def foreign(self) -> None:
        self._library.run(self._lib.link_host_foreign, self.slot)

    def internal_error(self) -> None:
        self._library.run(self._lib.link_host_internal_error, self.slot)

    def reboot(self) -> None:
        self._library.run(self._lib.link_host_reboot, self.slot)


class _Batch:
    """The ctypes arrays of one runtime's boards, for a call that steps them all."""

    def __init__(self, library: _Library, boards: Sequence[LinkNode]) -> None:
        count = len(boards)
        self.count = count
        # a board's firmware is typed as either engine's: this engine made these, CNodes all
        self.slots = (ctypes.c_int32 * count)(*(cast(CNode, board.firmware).slot for board in boards))
        self.readings = (ctypes.c_int32 * count)()
        self.flags = (ctypes.c_uint8 * count)()
        self.drive = (library.real * count)()
        self.hold = (ctypes.c_uint8 * count)()


class CEngine:
    """The nodes' logic in C: a CNode on each board; one call steps them all."""

    def __init__(self, library: str | os.PathLike | None = None) -> None:
        self.library = _library(Path(library) if library is not None else library_path())
        self._batches: dict[tuple[LinkNode, ...], _Batch] = {}

    def firmware(self, node_id: int, config: FirmwareConfig, *, codec: Codec, hal: Hal) -> CNode:
        """A board's firmware."""
        return CNode(self.library, node_id, config, codec=codec, hal=hal)

    def _batch(self, boards: tuple[LinkNode, ...]) -> _Batch:
        batch = self._batches.get(boards)
        if batch is None:
            batch = self._batches[boards] = _Batch(self.library, boards)
        return batch

    def step(self, boards: tuple[LinkNode, ...]) -> None:
        """One control period of every board, in one call (a hung board's valve as it was)."""
        batch = self._batch(boards)
        frozen = [board.frozen for board in boards]
        for board, hung in zip(boards, frozen):
            if hung:
                board.coast()
        batch.readings[:] = [0 if hung else board.read_encoder() for board, hung in zip(boards, frozen)]
        batch.flags[:] = [
            FROZEN if hung else ENCODER_OK if board.encoder_ok else 0 for board, hung in zip(boards, frozen)
        ]
        self.library.run(
            self.library.lib.link_host_step,
            batch.slots,
            batch.count,
            batch.readings,
            batch.flags,
            batch.drive,
            batch.hold,
        )
        for board, hung, u, held in zip(boards, frozen, batch.drive[:], batch.hold[:]):
            if not hung:
                board.actuate(None if held else u)

    def advance(self, boards: tuple[LinkNode, ...], steps: int) -> None:
        """`steps` control periods of every board: those in which every leg is held and nothing
        falls due (deferrable_steps) in one call for them all, the others one by one."""
        while steps:
            held = self.deferrable_steps(boards, steps)
            if held > 1:
                self._step_held(boards, held)
                steps -= held
            else:
                self.step(boards)
                steps -= 1

    def _step_held(self, boards: tuple[LinkNode, ...], steps: int) -> None:
        """`steps` periods of held legs: every reading first (each board's encoder in its turn,
        as one by one), one call, then each leg held as often."""
        count = len(boards)
        readings = (ctypes.c_int32 * (count * steps))(
            *(board.read_encoder() for board in boards for _ in range(steps))
        )
        flags = (ctypes.c_uint8 * count)(*(ENCODER_OK if board.encoder_ok else 0 for board in boards))
        held = (ctypes.c_uint8 * count)()
        batch = self._batch(boards)
        self.library.run(
            self.library.lib.link_host_step_held, batch.slots, count, readings, flags, steps, held
        )
        if not all(held):
            raise RuntimeError("C engine: a step deferred as idle drove a leg")
        for board in boards:
            for _ in range(steps):
                board.actuate(None)

    def deferrable_steps(self, boards: tuple[LinkNode, ...], most: int) -> int:
        """The steps every board may run late, at most `most` (none while one is frozen)."""
        if any(board.frozen for board in boards):
            return 0
        batch = self._batch(boards)
        return self.library.ask(self.library.lib.link_host_deferrable_steps, batch.slots, batch.count, most)

    def broadcast(
        self, boards: tuple[LinkNode, ...], msg: can.Message, kind: str, frame: Frame | None, since: int
    ) -> None:
        """A broadcast frame to every board: one call when none loses or corrupts it."""
        admitted = [board.admit(msg, kind) for board in boards]
        if all(each is msg for each in admitted):
            batch = self._batch(boards)
            self.library.run(
                self.library.lib.link_host_frame, batch.slots, batch.count, *frame_arguments(msg), since
            )
            return
        for board, each in zip(boards, admitted):
            if each is not None:
                board.firmware.handle(each, kind, None, since)
