"""The server file: how a client on this machine finds the one `stewart-host serve` and
proves it may command it. JSON {"port", "token", "pid", "url"}, readable by its user only
(mode 0600), at $STEWART_HOST_SERVER_FILE, else $XDG_RUNTIME_DIR/stewart-host/server.json,
else ~/.cache/stewart-host/server.json; removed when the server ends. Beside it, the lock file
(server.json.lock) that a server holds locked (flock) for its whole life, from before the
bring-up: one server per machine, whatever the timing, and a killed one's lock goes with it."""

from __future__ import annotations

import fcntl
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


def claim(path: Path):
    """Lock the server file's lock file for this process's life (the returned open file: keep
    it, close it at the end) and remove a stale server file; JobError naming the pid of the
    server that holds it. Children started with spawn do not inherit the lock."""
    lock_path = path.with_name(path.name + ".lock")
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        descriptor = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    except OSError as exc:
        raise InputError(f"{lock_path}: cannot open the server's lock file: {exc.strerror or exc}") from None
    lock = os.fdopen(descriptor, "r+", encoding="utf-8")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = lock.read().strip() or "unknown"
        lock.close()
        raise JobError(
            f"a stewart-host serve is already running (pid {holder}, {path}); stop it first"
        ) from None
    lock.seek(0)
    lock.truncate()
    lock.write(f"{os.getpid()}\n")
    lock.flush()
    path.unlink(missing_ok=True)  # a server that held the lock would still hold it: stale
    return lock


def write_server_file(path: Path, port: int, token: str) -> None:
    """Write the file with mode 0600 from its creation (its directory 0700 when made here)."""
    try:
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
