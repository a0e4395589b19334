"""``python -m jaxsel.apply``: the command itself is ``jaxsel.cli.apply``."""

from jaxsel.cli.apply import main

if __name__ == "__main__":
    main()
