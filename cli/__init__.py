"""The `lfd` command line (thin: parse the sub-command, compose the config, dispatch)."""
