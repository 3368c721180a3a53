"""The `dyadbot` command line. `main.py` assembles the sub-commands from the modules here."""
