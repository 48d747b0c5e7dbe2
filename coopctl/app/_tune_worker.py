"""A local tune worker: one interpreter that screens and confirms trials read from stdin.

:class:`coopctl.app.tune_pool.LocalPool` starts each worker as ``python -c`` on
:data:`BOOTSTRAP` (not through :mod:`multiprocessing`, so that it never imports the
caller's ``__main__``, as the sweep's workers do).  The protocol, one JSON line each:

1. the parent's ``sys.path``;
2. then, per job, ``[name, args]`` with ``name`` ``"screen"``
   (:func:`~coopctl.app.tune_eval.screen_trial`) or ``"confirm"``
   (:func:`~coopctl.app.tune_eval.confirm_trial`); the worker answers the function's
   result, or ``{"error": text}`` if it raised.  Anything else written to stdout goes
   to stderr.

End of input ends the worker (exit 0).  SIGINT during a job answers
``{"interrupted": ...}`` (a confirming run stops within a tick and writes its partial
folder first), then the worker exits 130.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from typing import Any

#: The worker's ``python -c`` code: read the parent's sys.path, then serve.
BOOTSTRAP = """\
import json, sys
try:
    sys.path[:] = json.loads(sys.stdin.readline())
    from coopctl.app._tune_worker import serve
except KeyboardInterrupt:
    raise SystemExit(130) from None
raise SystemExit(serve())
"""


def serve() -> int:
    """Answer jobs on stdin until it ends (see the module docstring)."""
    proto = os.fdopen(os.dup(sys.stdout.fileno()), "w", encoding="ascii")
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    from coopctl.app.tune_eval import confirm_trial, screen_trial

    calls: dict[str, Callable[..., dict[str, Any]]] = {"screen": screen_trial,
                                                      "confirm": confirm_trial}

    def answer(value: Any) -> None:
        proto.write(json.dumps(value) + "\n")
        proto.flush()

    try:
        for line in sys.stdin:
            if not line.strip():
                continue
            name, args = json.loads(line)
            try:
                out = calls[name](*args)
            except KeyboardInterrupt:
                answer({"interrupted": "interrupted: SIGINT"})
                return 130
            except Exception as exc:  # noqa: BLE001 - a failing trial is an answer
                out = {"error": f"{type(exc).__name__}: {exc}"}
            answer(out)
    except KeyboardInterrupt:
        return 130
    return 0
