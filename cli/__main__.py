"""``python -m cli``: the ``cogmap`` command."""

from cli.main import main

if __name__ == "__main__":
    raise SystemExit(main())
