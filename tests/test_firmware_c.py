"""The C firmware (firmware/) as firmware_sim's C engine: its generated configuration is
current, it is laid out as the binding says, it refuses the configurations firmware_sim
refuses (naming the same field), a runtime on it does what the Python engine does frame for
frame, and a missing library is one line and exit 1. The library is built by the c_library
fixture (make -C firmware); these tests fail where it cannot be built."""

from __future__ import annotations

import dataclasses
import logging

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim import cgen
from firmware_sim.benchhost import in_process
from firmware_sim.cengine import LIBRARY_VARIABLE, CEngine, from_struct, to_struct
from firmware_sim.config import SECTIONS, config_from_dict, default_config
from harness.processes import run_module
from protocol import Command, Fault, NodeState, default_codec
from stewart_common.errors import InputError, JobError

CODEC = default_codec()


def test_the_generated_configuration_is_current():
    for name, text in ((cgen.HEADER, cgen.render_header()), (cgen.SOURCE, cgen.render_source())):
        assert (cgen.DEFAULT_DIRECTORY / name).read_text(encoding="ascii") == text, (
            f"firmware/src/{name} is stale: python -m firmware_sim.cgen"
        )


def test_the_library_is_built_for_this_layout_in_double_and_in_float(c_library):
    assert CEngine(c_library).library.real.__name__ == "c_double"
    assert CEngine(c_library.with_name("libstewart_link_f32.so")).library.real.__name__ == "c_float"


def test_a_config_goes_to_the_c_and_back_unchanged():
    config = default_config().with_changes(actuator="ballscrew", timing={"interpolation": "linear"})
    assert from_struct(to_struct(config)) == config


class _Board:
    """A board of one node: the encoder reads 0 counts; frames are kept."""

    encoder_ok = True

    def __init__(self):
        self.sent = []

    def read_encoder(self):
        return 0

    def send(self, msg):
        self.sent.append(msg)


def _python_verdict(section: str, field: str, value: float) -> str | None:
    """The field firmware_sim's validation names for a config file setting one field, None if
    it takes it."""
    try:
        config_from_dict({section: {field: value}}, "c")
    except InputError as exc:
        return str(exc).split(": ")[1]
    return None


NUMBERS = [
    (section, field.name)
    for section in ("stroke", "encoder", "control", "limits", "timing")
    for field in dataclasses.fields(SECTIONS[section])
    if field.type == "float"
]


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(NUMBERS),
    st.one_of(st.floats(-1.0, 1.0), st.floats(-1e3, 1e3), st.sampled_from([0.0, -0.0, 1e-9, 0.0005, 1.0])),
)
def test_the_c_refuses_exactly_what_firmware_sim_refuses(c_library, where, value):
    """One field set to a drawn number: the C starts the node or names the field firmware_sim's
    own checks (sign rules, write bounds, cross-field rules) name."""
    section, field = where
    config = default_config().with_changes(**{section: {field: value}})
    expected = _python_verdict(section, field, value)
    engine = CEngine(c_library)
    try:
        engine.firmware(1, config, codec=CODEC, hal=_Board())
        found = None
    except JobError as exc:
        found = str(exc).rsplit(" ", 1)[-1]
    assert found == expected, (where, value)


def _run(engine: str):
    """Three nodes through bring-up, a move, a refused command, a parameter write, an emergency
    stop and a clear: every frame the host received and every leg's true extension."""
    with in_process((1, 2, 3), engine=engine, seed=3) as (runtime, host):
        host.wait_ready()
        host.bring_up()
        for k in range(1, 80):
            host.cycle(positions=min(k, 40) * 0.03 * 0.005)
        host.command(2, Command.HOME)
        host.command(1, Command.ENABLE)  # refused: already ENABLED
        for _ in range(40):
            host.cycle(positions={1: 0.006, 3: 0.006})
        host.send("estop", None, reason=1)
        for _ in range(20):
            host.cycle()
        host.param(3, 4, 0.05)  # VELOCITY_LIMIT, in FAULT
        host.command(3, Command.CLEAR_FAULT)
        host.drain(0.05)
        frames = [
            (f.kind, f.node, dict(f.signals)) for kind in sorted(host.frames) for f in host.frames[kind]
        ]
        nodes = runtime.nodes.values()
        return (
            frames,
            [node.true_extension for node in nodes],
            [(node.state, node.faults, node.counters, node.config) for node in nodes],
        )


def test_a_runtime_on_the_c_does_what_one_on_python_does(c_library, caplog):
    logs = {}
    for engine in ("python", "c"):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="firmware_sim"):
            logs[engine] = (_run(engine), [m for m in caplog.messages if "->" in m or "fault" in m])
    (python, python_log), (c, c_log) = logs["python"], logs["c"]
    assert c_log == python_log and any("fault ESTOP" in line for line in c_log)  # state changes, faults
    assert c[0] == python[0]  # every frame, to the bit
    assert c[1] == python[1]  # every leg, to the bit
    assert c[2] == python[2]
    states = [state for state, *_ in c[2]]
    assert states == [NodeState.FAULT, NodeState.FAULT, NodeState.DISABLED]
    assert c[2][0][1] == Fault.ESTOP and c[2][2][3].limits.velocity == pytest.approx(0.05)


@pytest.mark.slow
def test_a_missing_library_is_one_line_and_exit_1(tmp_path, monkeypatch):
    monkeypatch.setenv(LIBRARY_VARIABLE, str(tmp_path / "none.so"))
    missing = "none.so: library not found (build it with `make -C firmware`)"
    done = run_module(
        "firmware_sim", "--interface", "virtual", "--can", "nothing", "--engine", "c", timeout=60
    )
    assert done.returncode == 1 and done.stderr.strip().splitlines()[-1].endswith(missing), done.stderr
    assert "Traceback" not in done.stderr
    runs = tmp_path / "runs"
    done = run_module("host", "sim", "--engine", "c", "--no-plots", "--out", str(runs), timeout=120)
    assert (
        done.returncode == 1
        and done.stderr.strip() == f"stewart-host sim: error: C engine: {tmp_path}/{missing}"
    )
    assert not runs.exists()  # refused before a run directory was made


def test_two_runtimes_on_the_c_at_once_each_do_what_python_does(c_library):
    """Two runtimes in their own threads share the library (its one outbox, its slots): each
    run is still the Python engine's, frame for frame."""
    import threading

    expected, results = _run("python"), {}

    def run(name):
        results[name] = _run("c")

    threads = [threading.Thread(target=run, args=(name,)) for name in "ab"]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(120)
    assert results["a"] == expected and results["b"] == expected


def test_runtimes_dropped_one_after_another_give_back_their_slots(c_library):
    """A node and its board refer to each other, so a dropped runtime's slots are freed by the
    cycle collector: with it held off, more runtimes than the library has slots still start."""
    import gc

    from firmware_sim.cengine import SLOTS
    from firmware_sim.runtime import FirmwareRuntime

    gc.disable()
    try:
        for _ in range(SLOTS // 6 + 3):
            FirmwareRuntime(None, node_ids=range(1, 7), engine="c")
    finally:
        gc.enable()
