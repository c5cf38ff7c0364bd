"""Command-line applications; each module exposes ``add_arguments(parser)`` and ``run(args)``."""
