"""The `railmpc` command line: one subcommand per module, extra ones from entry points."""
