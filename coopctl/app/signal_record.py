"""SIGINT and SIGTERM recorded, not raised, while a sweep or a tune runs.

:class:`SignalRecord` is a context manager: inside it the two signals append their
names to :attr:`SignalRecord.names` (the caller polls it between its jobs and stops
cleanly) instead of raising ``KeyboardInterrupt`` or ending the process.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


class SignalRecord:
    """SIGINT and SIGTERM recorded, not raised, while the context is open.

    Main thread only: elsewhere nothing is installed and :attr:`names` stays empty.
    """

    def __init__(self) -> None:
        self.names: list[str] = []
        self._old: dict[int, Any] = {}

    def __enter__(self) -> SignalRecord:
        """Install the recording handlers (main thread only)."""
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._record)
        return self

    def _record(self, signum: int, frame: Any) -> None:
        self.names.append(signal.Signals(signum).name)

    def __exit__(self, *exc: object) -> None:
        """Restore the handlers that were installed before."""
        for sig, old in self._old.items():
            signal.signal(sig, old)
