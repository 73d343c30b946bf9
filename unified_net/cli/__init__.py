"""The `unified-net` command and its subcommands."""
