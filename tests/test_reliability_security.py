"""Security: every server or socket the project binds is on loopback; no file is loaded with
pickle, eval/exec, marshal or an unsafe YAML loader; remote CAN buses must be on this
machine; the parameter-write path refuses every value outside its documented bounds and
leaves the configuration as it was."""

from __future__ import annotations

import ast
import re
import struct
from pathlib import Path

import can
import pytest

from firmware_sim.node import PARAMETERS
from harness.direct import NODE, LoneNode
from harness.processes import REPO
from protocol import NodeState, Param, ParamResult, default_codec
from protocol.crc import e2e_crc
from protocol.params import WRITE_BOUNDS
from stewart_common.canbus import open_bus
from stewart_common.errors import InputError

SOURCES = sorted(
    p
    for top in (
        "stewart_common",
        "harness",
        "host",
        "firmware_sim",
        "protocol",
        "calibration",
        "benchmarks",
        "tests",
    )
    for p in (REPO / top).rglob("*.py")
)
LOOPBACK = {"127.0.0.1", "localhost", "::1"}
#: Calls that open a listening socket, and the argument position of the host to bind.
BINDERS = {
    "RemoteServer": 0,
    "bind": 0,
    "create_server": 0,
    "HTTPServer": 0,
    "TCPServer": 0,
    "ThreadingHTTPServer": 0,
    "serve": 1,
    "start_server": 1,
}


def _calls(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            yield name, node


def _literal(node):
    try:
        return ast.literal_eval(node)
    except ValueError:
        return None


def test_the_sources_are_found():
    assert len(SOURCES) > 50 and any(p.name == "link.py" for p in SOURCES)


def test_every_bind_is_loopback():
    found = []
    for path in SOURCES:
        for name, call in _calls(ast.parse(path.read_text(encoding="utf-8"))):
            if name not in BINDERS:
                continue
            where = f"{path.relative_to(REPO)}:{call.lineno}"
            position = BINDERS[name]
            host = (
                call.args[position]
                if len(call.args) > position
                else next((k.value for k in call.keywords if k.arg in ("host", "address", "hostname")), None)
            )
            if name == "bind" and isinstance(host, ast.Tuple) and host.elts:
                host = host.elts[0]  # (host, port): the port may be any expression
            value = _literal(host) if host is not None else None
            assert value in LOOPBACK, f"{where}: {name}(...) binds {value!r}, not loopback"
            found.append(where)
    assert found, "no server found at all: the scan is broken"


def test_no_wildcard_address_and_remote_server_cli_on_loopback():
    for path in SOURCES:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            code = line.split("#", 1)[0]
            if path.name == Path(__file__).name:
                continue
            assert "0.0.0.0" not in re.sub(r'"[^"]*(never|not|default)[^"]*"', "", code), f"{path}:{number}"
            if "can_remote" in code and "-H" in code:
                assert "127.0.0.1" in code, f"{path}:{number}: can_remote server not on loopback"


@pytest.mark.parametrize(
    "url", ["ws://10.0.0.5:54701/", "ws://example.org:54701/", "ws://[2001:db8::1]:1/", "ws://0.0.0.0:54701/"]
)
def test_remote_bus_off_this_machine_is_refused(url):
    with pytest.raises(InputError, match=r"127\.0\.0\.1/localhost only"):
        open_bus(url, "remote")


UNSAFE_MODULES = {"pickle", "cPickle", "dill", "shelve", "marshal", "jsonpickle"}
UNSAFE_CALLS = {"eval", "exec", "unsafe_load", "full_load", "load_all"}


@pytest.mark.slow
def test_no_pickle_eval_or_unsafe_yaml():
    for path in SOURCES:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        where = path.relative_to(REPO)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert not {a.name.split(".")[0] for a in node.names} & UNSAFE_MODULES, (
                    f"{where}:{node.lineno}"
                )
            elif isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] not in UNSAFE_MODULES, f"{where}:{node.lineno}"
        for name, call in _calls(tree):
            assert name not in UNSAFE_CALLS, f"{where}:{call.lineno}: {name}()"
            if (
                name == "load"
                and isinstance(call.func, ast.Attribute)
                and getattr(call.func.value, "id", "") == "yaml"
            ):
                loader = next(
                    (k.value for k in call.keywords if k.arg == "Loader"),
                    call.args[1] if len(call.args) > 1 else None,
                )
                assert loader is not None and "Safe" in ast.unparse(loader), (
                    f"{where}:{call.lineno}: yaml.load"
                )
            if name == "load" and any(k.arg == "allow_pickle" and _literal(k.value) for k in call.keywords):
                raise AssertionError(f"{where}:{call.lineno}: np.load(allow_pickle=True)")


# ------------------------------------------------------------------ parameter writes

CODEC = default_codec()


def _write(fuzz: LoneNode, param: Param, value: float, raw_value: bytes | None = None):
    """Send a parameter write (value as float32, or raw 4 bytes) and return the reply or None."""
    replies = []
    fuzz.runtime.bus.send = replies.append
    msg = fuzz.frame(
        "param_request", NODE, param=int(param), write=1, value=0.0 if raw_value is not None else value
    )
    if raw_value is not None:  # a value the encoder would refuse: packed by hand, with a good CRC
        data = bytearray(msg.data)
        data[4:8] = raw_value
        data[0] = e2e_crc(msg.arbitration_id, data)
        msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(data), is_extended_id=False)
    fuzz.deliver(msg)
    frames = [CODEC.decode(m) for m in replies]
    return next((f for f in frames if f.kind == "param_reply"), None)


def _outside(param: Param) -> list[float]:
    _, low, high = WRITE_BOUNDS[param]
    span = high - low
    return [
        low - max(1e-6, abs(low) * 1e-3),
        high + max(1e-6, abs(high) * 1e-3),
        low - span,
        high * 10 + 1,
        -1e6,
        1e6,
        0.0 if low > 0 else -0.6,
    ]


@pytest.mark.parametrize("param", list(Param), ids=lambda p: p.name)
def test_parameter_write_outside_its_bounds_is_refused(param):
    fuzz = LoneNode(enabled=False)
    assert fuzz.node.state is NodeState.DISABLED
    before = fuzz.node.config
    for value in _outside(param):
        reply = _write(fuzz, param, value)
        assert reply is not None and reply.signals["result"] is ParamResult.OUT_OF_RANGE, (param, value)
        assert fuzz.node.config == before
    for raw in (struct.pack("<f", float("nan")), struct.pack("<f", float("inf")), b"\xff\xff\xff\xff"):
        reply = _write(fuzz, param, 0.0, raw_value=raw)
        assert reply is None or reply.signals["result"] is ParamResult.OUT_OF_RANGE
        assert fuzz.node.config == before
    section, field = PARAMETERS[param]
    default = getattr(getattr(before, section), field)
    assert WRITE_BOUNDS[param][1] <= default <= WRITE_BOUNDS[param][2]  # the defaults are within the bounds


def test_parameter_write_within_bounds_is_applied():
    fuzz = LoneNode(enabled=False)
    reply = _write(fuzz, Param.HOST_HEARTBEAT_TIMEOUT, 0.5)
    assert reply.signals["result"] is ParamResult.OK and fuzz.node.config.timing.host_heartbeat_timeout == 0.5
