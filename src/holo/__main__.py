"""``python -m holo``: the ``holo`` command line."""

from holo.cli.main import main

raise SystemExit(main())
