"""Regenerated results replace only the text between their markers, atomically, and refuse files without them."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import load_script

from terrain_rl import _atomic as atomic
from terrain_rl.results import MissingMarkersError, markers, parse_results_args, require_markers, write_generated

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = markers("demo")
BEFORE = "# Results\n\nHand-written introduction, kept.\n\n"
AFTER = "\n\n## Tried and not shipped\n\nHand-written notes, kept.\n"


def block(body: str, name: str = "demo") -> str:
    begin, end = markers(name)
    return f"{begin}\n{body}\n{end}"


@pytest.fixture
def page(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(BEFORE + block("| old | table |") + AFTER)
    return path


def test_markers_are_the_documented_html_comments():
    assert markers("rovergrid") == ("<!-- BEGIN GENERATED: rovergrid -->", "<!-- END GENERATED: rovergrid -->")


def test_regeneration_replaces_only_the_block(page):
    write_generated(page, "demo", "| new | table |\n")
    assert page.read_text() == BEFORE + block("| new | table |") + AFTER
    write_generated(page, "demo", "| newer |")
    write_generated(page, "demo", "| newer |")  # idempotent: no blank lines pile up
    assert page.read_text() == BEFORE + block("| newer |") + AFTER


def test_other_blocks_and_text_between_blocks_survive(tmp_path):
    path = tmp_path / "two.md"
    path.write_text(BEFORE + block("a1", "a") + "\nbetween\n" + block("b1", "b") + AFTER)
    write_generated(path, "b", "b2")
    assert path.read_text() == BEFORE + block("a1", "a") + "\nbetween\n" + block("b2", "b") + AFTER


def test_new_file_is_created_with_markers(tmp_path):
    path = tmp_path / "sub" / "new.md"
    write_generated(path, "demo", "first\n")
    assert path.read_text() == block("first") + "\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # not the temp file's private 0600
    path.write_text("Hand-written heading\n\n" + path.read_text())
    write_generated(path, "demo", "second")
    assert path.read_text() == "Hand-written heading\n\n" + block("second") + "\n"


@pytest.mark.parametrize("text", [
    "Hand-written only.\n",
    f"{BEGIN}\nno end marker\n",
    f"no begin marker\n{END}\n",
    f"{END}\nreversed\n{BEGIN}\n",
    f"{BEGIN}\none\n{END}\n{BEGIN}\ntwo\n{END}\n",
    block("another block's markers", "other") + "\n",
], ids=["none", "begin only", "end only", "reversed", "twice", "other name"])
def test_file_without_its_markers_is_refused_and_untouched(tmp_path, text):
    path = tmp_path / "hand.md"
    path.write_text(text)
    with pytest.raises(MissingMarkersError, match="refusing to overwrite") as caught:
        write_generated(path, "demo", "generated")
    message = str(caught.value)
    assert str(path) in message and BEGIN in message and END in message
    with pytest.raises(MissingMarkersError):
        require_markers(path, "demo")
    assert path.read_text() == text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hand.md"]
    assert isinstance(caught.value, ValueError)  # an InputError: the command line prints it as one line


def test_a_results_command_line_checks_the_block_its_options_pick(tmp_path):
    # a script whose options pick the block (mujoco_transfer.py --route) checks that block's markers before the
    # run, for an abbreviated option too (argparse takes --rou for --route)
    path = tmp_path / "page.md"
    path.write_text(block("route's table", "route") + "\n")

    def pick(options):
        return "route" if options.route else "demo"

    def parser():
        made = argparse.ArgumentParser()
        made.add_argument("--route", action="store_true")
        return made

    args, argv = parse_results_args(parser(), ["--rou", "--write"], (path,), pick)
    assert args.route and args.write and argv == ["--rou", "--write"]
    with pytest.raises(MissingMarkersError, match="demo"):
        parse_results_args(parser(), ["--write"], (path,), pick)
    parse_results_args(parser(), [], (path,), pick)  # without --write no block is needed


def test_mode_of_an_existing_file_is_kept(page):
    page.chmod(0o640)
    write_generated(page, "demo", "new")
    assert stat.S_IMODE(page.stat().st_mode) == 0o640


def test_write_goes_through_a_temp_file_in_the_same_folder(page, monkeypatch):
    calls = []
    real_replace = os.replace

    def recording_replace(src, dst):
        calls.append((Path(src), Path(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", recording_replace)
    write_generated(page, "demo", "new")
    assert len(calls) == 1
    src, dst = calls[0]
    assert dst == page and src != page and src.parent == page.parent
    assert not src.exists()


class HalfWrite:
    """A file object that writes half of what it is given, then fails as a full disk would."""

    def __init__(self, real):
        self.real = real

    def write(self, text):
        self.real.write(text[: len(text) // 2])
        self.real.flush()
        raise OSError(28, "No space left on device")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.real.close()

    def __getattr__(self, name):
        return getattr(self.real, name)


def _fail(*args, **kwargs):
    raise OSError(5, "Input/output error")


@pytest.mark.parametrize("fault", ["torn write", "fsync fails", "rename fails"])
def test_interrupted_write_leaves_the_old_file(page, monkeypatch, fault):
    old = page.read_text()
    if fault == "torn write":
        real_open = open
        monkeypatch.setattr(atomic, "open", lambda *a, **k: HalfWrite(real_open(*a, **k)), raising=False)
    else:
        monkeypatch.setattr(atomic.os, "fsync" if fault == "fsync fails" else "replace", _fail)
    with pytest.raises(OSError):
        write_generated(page, "demo", "| new | table |\n" * 1000)
    assert page.read_text() == old
    assert sorted(p.name for p in page.parent.iterdir()) == ["page.md"]  # no temp file left behind


# --------------------------------------------------------------------- the project's own files and scripts
GENERATED_FILES = [
    ("README.md", "rovergrid"),
    ("docs/results/rovergrid.md", "rovergrid"),
    ("docs/results/fig7.md", "fig7"),
    ("docs/results/classifier_vs_threshold.md", "classifier_vs_threshold"),
    ("docs/results/classifier_vs_threshold.md", "las-leave-one-out"),
    *(("docs/results/oakland.md", f"oakland-contextual-oakland-3class-{variant}")
      for variant in ("uniform-rarest", "uniform-all", "balanced-all")),
]


@pytest.mark.parametrize(("relative", "name"), GENERATED_FILES)
def test_committed_results_have_their_markers(relative, name):
    require_markers(ROOT / relative, name)


def test_rovergrid_regeneration_keeps_tried_and_not_shipped(tmp_path):
    script = load_script("experiments/train_rovergrid.py")
    results_md, readme = tmp_path / "docs" / "results" / "rovergrid.md", tmp_path / "README.md"
    results_md.parent.mkdir(parents=True)
    shutil.copyfile(ROOT / "docs" / "results" / "rovergrid.md", results_md)
    shutil.copyfile(ROOT / "README.md", readme)
    before_results, before_readme = results_md.read_text(), readme.read_text()
    assert "#### Tried and not shipped" in before_results

    script.publish(lambda folder: f"NEW TABLE, links from {folder.name}", results=results_md, readme=readme)

    text = results_md.read_text()
    begin, end = markers("rovergrid")
    assert f"{begin}\nNEW TABLE, links from results\n{end}" in text
    assert "| policy | 81% |" not in text  # the old generated table is gone
    # Everything outside the block is byte for byte what it was.
    for old, new in ((before_results, text), (before_readme, readme.read_text())):
        assert old.split(begin)[0] == new.split(begin)[0]
        assert old.split(end)[1] == new.split(end)[1]
    assert text.split(end)[1].lstrip().startswith("#### Tried and not shipped: a turn-reversal penalty")
    assert "The shipped config misses the 90 % target" in readme.read_text().split(end)[1]


def test_rovergrid_refuses_a_readme_without_markers(tmp_path):
    script = load_script("experiments/train_rovergrid.py")
    readme = tmp_path / "README.md"
    begin, end = markers("rovergrid")
    readme.write_text((ROOT / "README.md").read_text().replace(begin, "").replace(end, ""))
    before = readme.read_text()
    with pytest.raises(MissingMarkersError):
        script.publish(lambda folder: "NEW", results=tmp_path / "rovergrid.md", readme=readme)
    assert readme.read_text() == before


@pytest.mark.parametrize("relative", ["README.md", "docs/results/rovergrid.md"])
def test_rovergrid_figure_links_resolve_from_each_file(relative):
    script = load_script("experiments/train_rovergrid.py")
    path = ROOT / relative
    links = script.figure_links(path.parent)
    targets = [(path.parent / line.split("](")[1].rstrip(")")).resolve() for line in links]
    assert targets == [ROOT / "docs" / "figures" / "rovergrid_learning_curve.png",
                       ROOT / "docs" / "figures" / "rovergrid_trajectories.png"]
    begin, end = markers("rovergrid")
    generated = path.read_text().split(begin)[1].split(end)[0]
    assert generated.rstrip("\n").endswith("\n".join(links))  # the committed block links the same way


def test_fig7_regenerates_its_committed_block_and_keeps_hand_written_text(tmp_path):
    """The command quoted in docs/results/fig7.md reproduces the committed table exactly."""
    (tmp_path / "experiments").mkdir()
    (tmp_path / "docs" / "results").mkdir(parents=True)
    shutil.copyfile(ROOT / "experiments" / "fig7_latent_vs_variance.py",
                    tmp_path / "experiments" / "fig7_latent_vs_variance.py")
    committed = (ROOT / "docs" / "results" / "fig7.md").read_text()
    copy = tmp_path / "docs" / "results" / "fig7.md"
    copy.write_text(BEFORE + committed.rstrip("\n") + AFTER)
    begin, end = markers("fig7")
    command = shlex.split(committed.split(begin)[1].split("`")[1])
    assert command[:2] == ["python", "experiments/fig7_latent_vs_variance.py"]
    subprocess.run([sys.executable, str(tmp_path / "experiments" / "fig7_latent_vs_variance.py"), *command[2:]],
                   cwd=tmp_path, check=True, capture_output=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert copy.read_text() == BEFORE + committed.rstrip("\n") + AFTER
    assert (tmp_path / "docs" / "figures" / "fig7_latent_vs_variance.png").is_file()


def test_classifier_report_from_committed_numbers_matches_committed_tables(tmp_path):
    script = load_script("experiments/classifier_vs_threshold.py")
    committed = ROOT / "docs" / "results" / "classifier_vs_threshold.md"
    out = tmp_path / committed.name
    out.write_text(BEFORE + committed.read_text().rstrip("\n") + AFTER)
    numbers = json.loads(committed.with_suffix(".json").read_text())
    script.publish(numbers, out, tmp_path / "figures", "python experiments/classifier_vs_threshold.py")
    assert out.read_text() == BEFORE + committed.read_text().rstrip("\n") + AFTER
    assert json.loads(out.with_suffix(".json").read_text()) == numbers
    assert len(list((tmp_path / "figures").glob("confusion_*.png"))) == 2 + len(numbers["las"])
