"""The ``cogmap`` command line: the one layer allowed to import every other."""
