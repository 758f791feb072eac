"""Sub-commands of the ``easypoly`` CLI, one module each (see :mod:`easypoly.cli`)."""


def config_help(preset: str) -> str:
    """Help text of a ``--config`` option whose default is ``preset`` (the rule is
    :mod:`easypoly.config.loader`'s)."""
    return (
        f"preset name or YAML file, or several joined by '+' (default: {preset}). A YAML file "
        f"extends the default preset ({preset}) unless it names its own under 'base:' (a "
        "preset, a path or a list; 'base: none' for the schema defaults alone); a saved config "
        "(tracks.config.yaml, config.yaml) stands alone"
    )
