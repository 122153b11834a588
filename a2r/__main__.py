"""``python -m a2r``: the same CLI as the ``a2r`` console script."""

from a2r.cli import app

app(prog_name="a2r")
