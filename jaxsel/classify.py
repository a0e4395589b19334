"""``python -m jaxsel.classify``: the command itself is ``jaxsel.cli.classify``."""

from jaxsel.cli.classify import main

if __name__ == "__main__":
    main()
