"""``python -m jaxsel.train``: the command itself is ``jaxsel.cli.train``."""

from jaxsel.cli.train import main

if __name__ == "__main__":
    main()
