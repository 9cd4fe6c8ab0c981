"""``python -m cli``: the ``cogmap`` command."""

from cli.main import main

raise SystemExit(main())
