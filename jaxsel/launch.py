"""``python -m jaxsel.launch``: the command itself is ``jaxsel.cli.launch``."""

from jaxsel.cli.launch import main

if __name__ == "__main__":
    main()
