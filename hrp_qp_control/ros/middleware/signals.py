"""SIGINT/SIGTERM as a clean-shutdown request, on either backend.

A Python signal handler only runs once the main thread is back in the interpreter, not while it
waits inside the middleware (a DDS or rcl wait set). So the handlers do nothing themselves; the
C-level wakeup fd, written at signal time, is watched by a thread that calls `on_signal()`, which
sets the backend's stop flag and wakes its wait. No KeyboardInterrupt is ever raised, so no
callback is cut halfway, and a second signal (a terminal's Ctrl-C under `ros2 launch` delivers
SIGINT twice) is the same request again.
"""

from __future__ import annotations

import signal
import socket
import threading

_sockets = None  # kept open for the life of the process


def install(on_signal) -> bool:
    """Route SIGINT and SIGTERM to `on_signal()` (called in a watcher thread). Once per process,
    from the main thread; False (nothing installed) otherwise."""
    global _sockets
    if _sockets is not None or threading.current_thread() is not threading.main_thread():
        return False
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: None)

    def watch():
        while reader.recv(1):
            on_signal()

    threading.Thread(target=watch, name="ros-signal-watch", daemon=True).start()
    _sockets = (reader, writer)
    return True


def ignore_from_now() -> None:
    """At the end of a node process: SIGINT/SIGTERM ignored. A late one (a second Ctrl-C) would
    otherwise kill it with -2 while it finishes: rclpy's shutdown and Python's finalization both put
    back the default handlers (Python leaves SIG_IGN in place). Not for a process that goes on:
    children inherit SIG_IGN."""
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN)
