"""One module per ``learig`` sub-command (see :data:`learig.rig.cli.COMMANDS`)."""
