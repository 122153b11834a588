"""Progress bars: shown on stderr for work to do, not at all for none."""

from __future__ import annotations

from a2r.progress import progress_bar


def test_a_bar_counts_its_steps_on_stderr(capsys):
    with progress_bar(2, "extract mira") as advance:
        advance()
        advance("loss 0.1")
    out = capsys.readouterr()
    assert "extract mira" in out.err and "2/2" in out.err and out.out == ""


def test_nothing_to_do_shows_no_bar(capsys):
    with progress_bar(0, "extract bolt") as advance:
        advance()  # harmless
    assert "extract bolt" not in capsys.readouterr().err
