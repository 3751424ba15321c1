"""Cheap reruns: a report part is reused when its key matches, built again when an input moved."""

import json
import os

import pytest

from cartpos.cli.main import main
from cartpos.infra.io import output_dir
from cartpos.report import reuse as reuse_mod
from cartpos.report.reuse import REUSE_MANIFEST, Reuse, part_key, store_digest
from conftest import TINY_REPRODUCE


def publish(out, part="figures", key="k1", text="one", data=None):
    """Commit one output set holding ``<part>/a.txt`` and the manifest; return the Reuse."""
    with output_dir(out) as stage:
        reuse = Reuse(out)
        if not reuse.take(part, key, stage):
            (stage / part).mkdir()
            (stage / part / "a.txt").write_text(text)
            reuse.keep(part, key, stage, [part], data)
        reuse.write(stage)
    return reuse


def test_a_matching_key_links_the_previous_files(tmp_path):
    out = tmp_path / "out"
    first = publish(out, data={"n": 1})
    assert first.reused == []
    second = publish(out, text="never written")
    assert second.reused == ["figures"]
    assert second.data("figures") == {"n": 1}
    assert (out / "figures" / "a.txt").read_text() == "one"
    manifest = json.loads((out / REUSE_MANIFEST).read_text())
    assert manifest["parts"]["figures"]["files"]["figures/a.txt"][0] == 3  # bytes


def test_another_key_builds_again(tmp_path):
    out = tmp_path / "out"
    publish(out)
    again = publish(out, key="k2", text="two")
    assert again.reused == []
    assert (out / "figures" / "a.txt").read_text() == "two"


@pytest.mark.parametrize("damage", [
    "{not json", "[]", '{"format": 99, "parts": {}}', '{"format": 1, "parts": []}',
    '{"format": 1, "parts": {"figures": {"key": "k1", "files": {"../../etc/x": [1, "h"]}}}}',
    '{"format": 1, "parts": {"figures": {"key": "k1", "files": {"figures/a.txt": "big"}}}}',
])
def test_a_damaged_manifest_means_build_never_a_traceback(tmp_path, damage):
    out = tmp_path / "out"
    publish(out)
    manifest = out / ".cartpos" / "current" / REUSE_MANIFEST
    os.unlink(manifest)  # a hard link may be shared with nothing; write a new file
    manifest.write_text(damage)
    again = publish(out, text="rebuilt")
    assert again.reused == []
    assert (out / "figures" / "a.txt").read_text() == "rebuilt"


def test_a_changed_file_is_not_reused(tmp_path):
    out = tmp_path / "out"
    publish(out)
    victim = out / ".cartpos" / "current" / "figures" / "a.txt"
    os.unlink(victim)
    victim.write_text("two")  # same size, other bytes
    assert not Reuse(out).matches("figures", "k1")
    assert Reuse(out).matches("figures", "k2") is False


def test_part_key_moves_with_inputs_and_code(monkeypatch):
    base = part_key("figures", runs="abc")
    assert base == part_key("figures", runs="abc")
    assert base != part_key("figures", runs="abd")
    assert base != part_key("claims", runs="abc")
    monkeypatch.setattr(reuse_mod, "code_fingerprint", lambda: "edited")
    assert base != part_key("figures", runs="abc")


def test_store_digest_of_a_missing_and_a_foreign_file(tmp_path):
    assert store_digest(tmp_path / "none.sqlite") == "absent"
    (tmp_path / "junk.sqlite").write_text("not a store")
    assert store_digest(tmp_path / "junk.sqlite") == "unreadable"


@pytest.mark.slow
def test_a_rerun_reuses_and_a_new_input_rebuilds(tmp_path, monkeypatch):
    out = tmp_path / "r"
    args = ["reproduce", "--out", str(out), "--integrator", "paper-code", *TINY_REPRODUCE]

    def run(seeds: str) -> dict:
        assert main([*args, "--seeds", seeds]) == 0
        return json.loads((out / "timings.json").read_text())

    assert run("1")["reused"] == []
    claims = (out / "claims.json").read_bytes()
    figure = os.stat(out / "figures" / "fig00_dynamics_finding.png")
    digest = store_digest(out / "paper.sqlite")
    # nothing new: every part linked, the claims' bytes unchanged
    assert run("1")["reused"] == ["claims", "figures"]
    assert (out / "claims.json").read_bytes() == claims
    assert os.stat(out / "figures" / "fig00_dynamics_finding.png").st_ino == figure.st_ino
    # one more seed: new runs in the store, every part built again
    assert run("2")["reused"] == []
    assert store_digest(out / "paper.sqlite") != digest
    # the code changed: built again
    monkeypatch.setattr(reuse_mod, "code_fingerprint", lambda: "edited")
    assert run("2")["reused"] == []
