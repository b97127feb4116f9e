"""One module per ``loopgraph`` sub-command.

Each module has ``register(subparsers)``, which adds its parser and sets ``handler`` to the
function that runs it (``handler(args) -> exit code``). ``COMMANDS`` lists them in help order.
"""

COMMANDS = ("simulate", "process", "view")
