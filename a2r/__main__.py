"""``python -m a2r``: the same CLI as the ``a2r`` console script."""

from a2r.cli import main

if __name__ == "__main__":  # worker processes import the main module: they must not rerun the CLI
    main()
