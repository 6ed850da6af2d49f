"""Dataset cards: one per standard dataset, rendered from the spec and the records, current
with the committed records, the same bytes for the same records."""
from __future__ import annotations

from smcbench.records import load
from smcbench.site import dataset_card, write_cards
from smcbench.spec import resolve, standard_names

from conftest import ROOT, run_main


def test_committed_cards_are_current():
    recs = load(ROOT / "results")
    for name in standard_names():
        path = ROOT / "datasets" / f"{name}.md"
        assert path.exists(), f"{path} missing: run smcbench cards"
        assert path.read_text() == dataset_card(name, recs), f"{path} is stale: run smcbench cards"


def test_a_card_says_what_the_dataset_is_and_ignores_other_records():
    recs = load(ROOT / "results" / "wall")
    card = dataset_card("wall", recs)
    spec = resolve("wall")
    assert card.startswith(f"# wall (v{spec.version})") and spec.description in card
    assert all(h in card for h in spec.content_sha256.values())
    assert "| spectral |" in card and "headline metric `ari`" in card
    assert dataset_card("wall", recs) == card                       # deterministic
    assert "| spectral |" not in dataset_card("objects", recs)      # only its own records
    private = [r for r in recs if r.method.label == "spectral"][:1]
    raw = private[0].to_dict()
    raw["dataset"] = dict(raw["dataset"], private_seed=7)
    assert "| spectral |" not in dataset_card("wall", [raw])        # public runs only


def test_cards_command_writes_one_card_per_standard_dataset(tmp_path, capsys):
    code, out, _ = run_main(capsys, "cards", "--results", str(ROOT / "results" / "wall"),
                            "--out", str(tmp_path))
    assert code == 0
    assert sorted(p.stem for p in tmp_path.glob("*.md")) == standard_names()
    assert len(out.splitlines()) == len(standard_names())
    assert "| method |" not in write_cards([], tmp_path)[0].read_text()   # no records: no table
