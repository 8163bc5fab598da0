"""``python -m fosplan.cli``: the ``fosplan`` command line."""

from fosplan.cli.root import main

if __name__ == "__main__":
    main()
