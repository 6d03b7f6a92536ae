"""The ``holo`` command line."""
