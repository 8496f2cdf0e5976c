"""The ``prsa`` command line. Sub-command modules import only typer at top level."""
