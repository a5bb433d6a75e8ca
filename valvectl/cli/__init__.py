"""The thin command-line shell (Typer). Commands load config, call the core,
write results and print a screenful of summary."""
