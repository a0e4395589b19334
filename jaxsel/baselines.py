"""``python -m jaxsel.baselines``: the command itself is ``jaxsel.cli.baselines``."""

from jaxsel.cli.baselines import main

if __name__ == "__main__":
    main()
