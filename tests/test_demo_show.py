"""The demo show: reproducible deliveries that ingest cleanly and look like animator work."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
import yaml

from a2r.augment import speech_level
from a2r.demo.animator import NEVER_KEYED
from a2r.demo.recording import LEVEL_DBFS, RATES
from a2r.demo.rigs import RIGS
from a2r.demo.script import estimate_seconds
from a2r.demo.show import (
    CAST,
    UNSEEN_VOICES,
    generate_show,
    recording_chain,
    render_line,
    show_lines,
    write_delivery,
)
from a2r.demo.speech import synthesize
from a2r.evaluation import pause_frames, speech_pause_motion_ratio, speech_spans
from a2r.formats import read_curves
from a2r.layout import ProjectPaths
from a2r.phones import read_phones
from a2r.rig import load_registry

REPO = Path(__file__).resolve().parents[1]
SECONDS = 4.0  # a short show: one line per emotion and the twelve pick-ups, per character
SEED = 3


@pytest.fixture(scope="module")
def registry():
    return load_registry(REPO / "registry")


@pytest.fixture(scope="module")
def show(tmp_path_factory, registry):
    out = tmp_path_factory.mktemp("show") / "shots"
    shows = generate_show(
        out, registry, "small", seed=SEED, pictures=out.parent / "pictures", seconds_per_emotion=SECONDS
    )
    return out, shows


def files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def delivered(out: Path):
    """(member, line, shot folder) of every delivered shot, with the line as the script plans it."""
    for index, member in enumerate(CAST):
        for line in show_lines("small", SEED, index, SECONDS):
            yield member, line, out / member.character / line.shot_id


def mouth(clip, character) -> np.ndarray:
    """(T, K) the clip's mouth and tongue controllers over its frames, each scaled to its range."""
    first, last = clip.frame_range
    frames = np.arange(first, last + 1)
    columns = []
    for name in character.region_controllers("mouth") + character.region_controllers("tongue"):
        spec = character.controller(name)
        values = clip.curves[name].sample(frames) if name in clip.curves else np.full(len(frames), spec.min)
        columns.append((values - spec.min) / (spec.max - spec.min))
    return np.stack(columns, axis=1)


def test_same_seed_gives_byte_identical_deliveries_and_another_seed_other_lines(show, registry, tmp_path):
    out, _ = show
    again = tmp_path / "again"
    generate_show(again, registry, "small", seed=SEED, seconds_per_emotion=SECONDS)
    assert files(again) == files(out)
    other = tmp_path / "other"
    generate_show(other, registry, "small", seed=4, seconds_per_emotion=SECONDS)
    texts = lambda root: {json.loads(p.read_text())["text"] for p in root.rglob("phones.json")}  # noqa: E731
    assert texts(other).isdisjoint(texts(out))


def test_each_character_is_delivered_in_its_own_format_and_rate(show, registry):
    out, shows = show
    for member in CAST:
        shots = sorted((out / member.character).iterdir())
        assert shots, member.character
        for shot in shots:
            names = {p.name for p in shot.iterdir()}
            assert names == {"audio.wav", f"curves.{member.curves_format}", "shot.yaml", "phones.json"}
        clip = read_curves(shots[0] / f"curves.{member.curves_format}")
        assert clip.fps == registry[member.character].fps
        assert clip.frame_range[0] == member.start_frame
        spec = yaml.safe_load((shots[0] / "shot.yaml").read_text())
        assert spec["emotion"] in registry[member.character].emotions
    holdout = [p.parent.name for p in out.rglob("shot.yaml") if yaml.safe_load(p.read_text())["holdout"]]
    assert holdout and all(name.startswith("pickup_") for name in holdout)
    assert all(s.picture is not None and s.picture.read_bytes()[:4] == b"\x89PNG" for s in shows)


def test_lines_are_phrases_joined_by_pauses_with_room_tone_around(show):
    out, _ = show
    for member, line, folder in delivered(out):
        info = sf.info(folder / "audio.wav")
        phones = read_phones(folder / "phones.json")
        assert phones[0][0] == 0.0 and all(a[1] == b[0] for a, b in zip(phones, phones[1:]))
        assert phones[-1][1] == pytest.approx(info.frames / info.samplerate, abs=1e-9)  # phones end with the audio
        assert 2.0 <= info.duration <= 15.0, (line.shot_id, info.duration)
        assert 1 <= len(line.phrases) <= 4 and len(line.gaps_s) == len(line.phrases) + 1
        assert all(0.2 <= p <= 1.5 for p in line.pauses_s) and all(
            0.15 <= g <= 0.6 for g in (line.gaps_s[0], line.gaps_s[-1])
        )
        silences = [end - start for start, end, phone in phones if phone == "SIL"]
        assert silences[0] == pytest.approx(line.gaps_s[0], abs=1e-4)
        assert line.gaps_s[-1] - 1e-4 <= silences[-1] <= line.gaps_s[-1] + 0.021  # the tail ends on a whole sample
        rest = iter(silences[1:-1])  # each pause is a silence of its own, in order (espeak adds a few)
        assert all(any(abs(s - p) < 1e-4 for s in rest) for p in line.pauses_s), line.shot_id
        assert json.loads((folder / "phones.json").read_text())["text"] == line.text
    for index, member in enumerate(CAST):
        pickups = [sf.info(f / "audio.wav").duration for m, line, f in delivered(out) if m == member and line.holdout]
        assert len(pickups) == 12 and sum(d > 10.0 for d in pickups) >= 2, pickups


def test_line_lengths_spread_and_the_sizes_keep_their_frames():
    for size, seconds in (("small", 141.0), ("paper", 405.0)):  # about 3,400 and 9,800 frames at 24 fps
        for index in range(len(CAST)):
            lines = show_lines(size, 0, index)
            lengths = np.array([estimate_seconds(line) for line in lines])
            assert np.all((lengths >= 2.0) & (lengths <= 14.0)), size
            assert np.mean((lengths >= 3.0) & (lengths <= 9.0)) >= 0.55, size
            assert np.sum(lengths > 10.0) >= 2 and np.sum(lengths[[line.holdout for line in lines]] > 10.0) >= 2
            assert lengths.sum() == pytest.approx(seconds, rel=0.08), size
            assert sum(len(line.phrases) > 1 for line in lines) >= len(lines) / 3, size
            assert any(line.breaths and any(line.breaths) for line in lines)


def test_sessions_take_turns_among_the_actors_voices_never_an_unseen_one():
    assert len(UNSEEN_VOICES) >= 4 and len(set(UNSEEN_VOICES)) == len(UNSEEN_VOICES)
    assert {"m", "f"} <= {v.split("+")[1][0] for v in UNSEEN_VOICES}  # male and female variants
    assert len({v.split("+")[0] for v in UNSEEN_VOICES}) >= 3  # other accents too
    assert not set(UNSEEN_VOICES) & {v for m in CAST for v in m.voices}
    for voice in UNSEEN_VOICES:
        assert synthesize("Bob bought a boat.", voice).duration_s > 0.5
    for index, member in enumerate(CAST):
        lines = show_lines("small", 0, index)
        sessions = {line.session.name: line.session for line in lines}
        assert {s.voice for s in sessions.values()} <= set(member.voices)
        assert len({s.voice for s in sessions.values()}) > 1
        assert len({s.booth for s in sessions.values()}) == len(sessions)
        for emotion in {line.emotion for line in lines if not line.holdout}:
            names = [line.session.name for line in lines if line.emotion == emotion and not line.holdout]
            assert names == sorted(names)  # a sequence is recorded in order, session after session
        pickups = {line.session.name for line in lines if line.holdout}
        assert pickups.isdisjoint(line.session.name for line in lines if not line.holdout)


def test_each_shot_is_recorded_through_its_sessions_booth(show):
    out, _ = show
    rates = set()
    for member, line, folder in delivered(out):
        samples, rate = sf.read(folder / "audio.wav", dtype="float32")
        chain = recording_chain(line, member, SEED)
        assert rate == chain.rate == line.session.booth.rate and rate in RATES
        assert LEVEL_DBFS[0] <= chain.level_dbfs <= LEVEL_DBFS[1]
        assert chain.level_dbfs - 2.0 <= speech_level(samples, rate) <= chain.level_dbfs + 0.5, line.shot_id
        assert np.abs(samples).max() < 0.95  # the limiter keeps hot takes from clipping
        lead = samples[: round(line.gaps_s[0] * rate)]
        assert np.sqrt(np.mean(lead**2)) > 0  # room tone, not digital silence
        rates.add(rate)
    assert len(rates) > 1


def test_the_mouth_settles_and_holds_still_in_pauses(show, registry):
    out, _ = show
    for member in CAST:
        character = registry[member.character]
        curves, masks, hold, speech = [], [], [], []
        for m, line, folder in delivered(out):
            if m != member:
                continue
            clip = read_curves(folder / f"curves.{member.curves_format}")
            values = mouth(clip, character)
            phones = read_phones(folder / "phones.json")
            talking, pause = pause_frames(phones, len(values), character.fps)
            # the pause's own frames: after the mouth settles (3 frames) and before the next phrase's
            # lead and anticipation (6 frames)
            times = np.arange(len(values)) / character.fps
            near = np.zeros(len(values), dtype=bool)
            for start, end in speech_spans(phones):
                near |= (times >= start - 7 / character.fps) & (times < end + 4 / character.fps)
            motion = np.abs(np.diff(values, axis=0)).mean(axis=1)
            held = (pause & ~near)[1:]
            if held.sum() >= 6:
                assert motion[held].mean() < 0.25 * motion[talking[1:]].mean(), line.shot_id
            curves.append(values)
            masks.append((talking, pause))
            hold.append(motion[held])
            speech.append(motion[talking[1:]])
        assert np.concatenate(hold).mean() < 0.1 * np.concatenate(speech).mean()
        # over whole pauses, settling into them and leaving them included, still well under speech
        assert speech_pause_motion_ratio(curves, masks) > 1.6


def test_render_line_gives_the_delivery_or_the_same_performance_in_another_voice(show, registry, tmp_path):
    out, _ = show
    member, character = CAST[0], registry[CAST[0].character]
    lines = show_lines("small", SEED, 0, SECONDS)
    line = max(lines, key=lambda line: (len(line.phrases), line.index))
    rendered = render_line(line, member, character, seed=SEED)
    write_delivery(tmp_path / line.shot_id, line, rendered, member)
    assert files(tmp_path / line.shot_id) == files(out / member.character / line.shot_id)

    voice = UNSEEN_VOICES[0]
    other = render_line(line, member, character, seed=SEED, voice=voice)
    assert other.sample_rate == rendered.sample_rate and other.phones != rendered.phones
    pauses = [end - start for start, end, phone in other.phones if phone == "SIL"]
    rest = iter(pauses[1:-1])
    assert all(any(abs(s - p) < 1e-4 for s in rest) for p in line.pauses_s)
    assert pauses[0] == pytest.approx(line.gaps_s[0], abs=1e-4)
    first, last = other.clip.frame_range
    assert first == member.start_frame and last - first + 1 == int(np.ceil(other.duration_s * character.fps))
    assert len(other.samples) == round(other.duration_s * other.sample_rate)

    clean = render_line(line, member, character, seed=SEED, chain=False)
    assert clean.sample_rate == 22050 and not clean.samples[: round(line.gaps_s[0] * 22050)].any()
    assert clean.phones == rendered.phones and clean.clip.curves.keys() == rendered.clip.curves.keys()


def test_animation_statistics_are_an_animators(show):
    _, shows = show
    for s in shows:
        st = s.stats
        assert 1.5 <= st["keys_per_second_median"] <= 12.0, st  # few keys in pauses: the mouth holds
        assert st["keys_per_second_max"] < 0.8 * 24, st  # never a key on every frame
        assert st["bilabial_closed_share"] == 1.0, st
        assert 1.0 <= st["mean_lead_frames"] <= 3.0, st
        assert st["shots_over_4s_with_blinks"] == 1.0, st


def test_emotion_layers_differ_between_emotions(show, registry):
    out, _ = show
    rig = RIGS["mira"]
    smile = rig["smile_L"].controller
    furrow = rig["brow_furrow"].controller
    means: dict[str, dict[str, list[float]]] = {}
    for shot in (out / "mira").iterdir():
        emotion = yaml.safe_load((shot / "shot.yaml").read_text())["emotion"]
        clip = read_curves(shot / "curves.anim")
        first, last = clip.frame_range
        frames = np.arange(first, last + 1)
        for name, controller in (("smile", smile), ("furrow", furrow)):
            curve = clip.curves.get(controller)
            value = float(np.mean(curve.sample(frames))) if curve is not None else 0.0
            means.setdefault(name, {}).setdefault(emotion, []).append(value)
    mean = {k: {e: float(np.mean(v)) for e, v in d.items()} for k, d in means.items()}
    assert mean["smile"]["happy"] > mean["smile"]["neutral"] > mean["smile"]["sad"] - 1e-9
    assert mean["furrow"]["angry"] > mean["furrow"]["neutral"]


@pytest.mark.integration
def test_every_generated_shot_ingests_cleanly(show, tmp_path, prefect_harness):
    from flows.ingest import ingest

    out, _ = show
    root = tmp_path / "project"
    shutil.copytree(REPO / "registry", root / "registry")
    shutil.copytree(out, root / "data" / "shots")
    summaries = {s.character: s for s in ingest(root=str(root), record_versions=False)}
    paths = ProjectPaths.at(root)
    for member in CAST:
        s = summaries[member.character]
        assert not s.quarantined, s.quarantined
        assert len(s.accepted) == len(list((out / member.character).iterdir()))
        for controller in NEVER_KEYED[member.character]:
            assert s.dropped.get(controller) == "no key in any shot", s.dropped
        shots = pd.read_parquet(paths.shots_table(member.character))
        assert shots.loc[shots["holdout"], "shot"].str.startswith("pickup_").all() and shots["holdout"].any()


def test_cli_prints_the_statistics(tmp_path):
    shutil.copytree(REPO / "registry", tmp_path / "registry")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "a2r",
            "demo-show",
            "--root",
            str(tmp_path),
            "--out",
            str(tmp_path / "shots"),
            "--size",
            "bogus",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and "unknown size 'bogus'" in run.stderr
