"""``python -m jaxsel.simulate``: the command itself is ``jaxsel.cli.simulate``."""

from jaxsel.cli.simulate import main

if __name__ == "__main__":
    main()
