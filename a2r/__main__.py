"""``python -m a2r``: the same CLI as the ``a2r`` console script."""

from a2r.cli import app

if __name__ == "__main__":  # worker processes import the main module: they must not rerun the CLI
    app(prog_name="a2r")
