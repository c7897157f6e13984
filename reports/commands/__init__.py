"""One module per `touchability` subcommand (see reports/cli.py)."""
