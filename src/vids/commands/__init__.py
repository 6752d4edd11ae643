"""CLI sub-commands, one module each (see :data:`vids.cli.COMMANDS`)."""
