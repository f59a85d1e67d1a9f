"""The server file: how a client on this machine finds the one `stewart-host serve` and
proves it may command it. JSON {"port", "token", "pid", "url"}, readable by its user only
(mode 0600), at $STEWART_HOST_SERVER_FILE, else $XDG_RUNTIME_DIR/stewart-host/server.json,
else ~/.cache/stewart-host/server.json; removed when the server ends."""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

from stewart_common.errors import InputError, JobError


class NoServer(JobError):
    """No server file, or its server is gone."""


def server_file() -> Path:
    """Where the server file is (see the module's docstring)."""
    if os.environ.get("STEWART_HOST_SERVER_FILE"):
        return Path(os.environ["STEWART_HOST_SERVER_FILE"])
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    base = Path(runtime) if runtime else Path.home() / ".cache"
    return base / "stewart-host" / "server.json"


def new_token() -> str:
    """A fresh secret for one server's life (32 random bytes, URL-safe text)."""
    return secrets.token_urlsafe(32)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def claim(path: Path) -> None:
    """Refuse to start a second server (JobError naming its pid); a stale file is removed."""
    try:
        pid = int(json.loads(path.read_text(encoding="utf-8"))["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        pid = None
    if pid is not None and pid != os.getpid() and _alive(pid):
        raise JobError(f"a stewart-host serve is already running (pid {pid}, {path}); stop it first")
    path.unlink(missing_ok=True)


def write_server_file(path: Path, port: int, token: str) -> None:
    """Write the file with mode 0600 from its creation (its directory 0700 when made here)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        temporary = path.with_name(f".{path.name}.{os.getpid()}")
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
            json.dump(
                {"port": port, "token": token, "pid": os.getpid(), "url": f"http://127.0.0.1:{port}/"}, handle
            )
        os.replace(temporary, path)
    except OSError as exc:
        raise InputError(f"{path}: cannot write the server file: {exc.strerror or exc}") from None


def remove_server_file(path: Path) -> None:
    """Remove the file if it is still this process's."""
    try:
        if json.loads(path.read_text(encoding="utf-8")).get("pid") == os.getpid():
            path.unlink()
    except (OSError, ValueError, AttributeError):
        pass


def read_server_file(path: Path | None = None) -> dict:
    """{"port", "token", "pid", "url"} of the running server; NoServer with one line when
    there is none."""
    path = server_file() if path is None else path
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        port, token, pid = int(data["port"]), str(data["token"]), int(data["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        raise NoServer(f"no stewart-host serve running (looked in {path})") from None
    if not _alive(pid):
        raise NoServer(f"no stewart-host serve running (looked in {path})")
    return {"port": port, "token": token, "pid": pid, "url": f"http://127.0.0.1:{port}/"}
