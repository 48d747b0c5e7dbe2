"""``python -m coopctl``: the command line (:func:`coopctl.app.cli.main`)."""

from coopctl.app.cli import main

raise SystemExit(main())
