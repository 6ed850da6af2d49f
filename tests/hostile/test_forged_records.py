"""Hostile records: forged ✓ marks, markdown injection, malformed records sealed to look valid.

The digest is unkeyed, so every record here is re-sealed after editing, as a forger would: only
the Ed25519 signature of a trusted maintainer key makes a row ✓ verified, nothing a record
carries reaches the markdown unescaped, and a wrong field is a one-line error naming the file.
"""
from __future__ import annotations

import base64
import copy
import json
import os
import stat

import pytest
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from smcbench import cli, signing
from smcbench.leaderboard import (LeaderboardError, load_records, md_cell, plain_code_path, render,
                                  write_leaderboard)
from smcbench.records import RecordError, read_record, seal
from smcbench.signing import SigningError, key_id, sign_record, verify_record

from conftest import ROOT

#: a real committed record (wall, seed 0, known-k): its dataset hash matches the spec
BASE = ROOT / "results" / "wall" / "spectral-58985d77__known-k__s0.json"
DELETE = object()


@pytest.fixture(scope="module")
def base():
    return read_record(BASE)


@pytest.fixture(scope="module")
def trusted():
    """A test maintainer key (its public half stands in for maintainers.json)."""
    return Ed25519PrivateKey.generate()


def _private(base, **method):
    """A hand-made private-seed record of a submitted method with a perfect score, sealed."""
    rec = copy.deepcopy(base)
    rec["method"].update({"name": "submissions/mine.py:Mine", "label": "Mine", "params": {},
                          "reference": False, "code": "submissions/mine.py"}, **method)
    rec["dataset"].update(private_seed=123456789, private_instance_seed=987654321,
                          content_sha256="f" * 64)
    rec["metrics"].update(ari=1.0, ami=1.0)
    return seal({k: v for k, v in rec.items() if k != "digest"})


def _write(results, rec, name="rec.json"):
    path = results / "wall" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec, indent=1))
    return path


def _cells(line: str) -> list[str]:
    """The cells of a markdown table line, split as GFM does: on pipes not escaped by '\\'."""
    cells, cur, i = [], "", 0
    while i < len(line):
        c = line[i]
        if c == "\\" and i + 1 < len(line):
            cur += line[i:i + 2]
            i += 2
            continue
        if c == "|":
            cells.append(cur)
            cur = ""
        else:
            cur += c
        i += 1
    cells.append(cur)
    return cells[1:-1]


def _unescaped(text: str, chars: str) -> list[str]:
    """The characters of ``chars`` in ``text`` that are not backslash-escaped."""
    out, i = [], 0
    while i < len(text):
        if text[i] == "\\":
            i += 2
            continue
        if text[i] in chars:
            out.append(text[i])
        i += 1
    return out


def _section(text: str, title: str) -> list[str]:
    lines = text.split("\n")
    i = lines.index(title)
    j = next(k for k in range(i + 2, len(lines)) if not lines[k].startswith("|"))
    return lines[i + 2:j]


def _one_line_error(capsys, results, out, path, *needles):
    out.write_text("the old leaderboard\n")
    before = out.read_bytes()
    rc = cli.main(["leaderboard", "--results", str(results), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1 and err.startswith("smcbench: error: "), err
    assert str(path) in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    assert out.read_bytes() == before


# -- forged ✓ marks ----------------------------------------------------------------------------
def test_an_unsigned_private_seed_record_renders_without_the_verified_mark(base, tmp_path):
    _write(tmp_path / "results", _private(base))
    text = render([rec for _, rec in load_records(tmp_path / "results")])
    row, = [line for line in _section(text, "## wall — known-k")[2:]]
    assert "✓" not in row and "(private seed, unsigned)" in row and "| 1.000 | best |" in row
    assert "✓" not in "\n".join(_section(text, "## Headline (known-k track; wall-unknown-k: "
                                               "unknown-k track)"))


def test_a_record_signed_by_a_trusted_key_renders_as_verified(base, trusted, tmp_path):
    _write(tmp_path / "results", sign_record(_private(base), trusted))
    keys = [trusted.public_key()]
    text = render([rec for _, rec in load_records(tmp_path / "results", keys=keys)], keys=keys)
    row, = _section(text, "## wall — known-k")[2:]
    assert row.split(" | ")[1] == "[Mine](submissions/mine.py) ✓ verified"
    assert "| Mine ✓ |" in text
    assert "signed by a maintainer key listed in `smcbench/keys/maintainers.json`" in text


def test_the_cli_marks_records_signed_by_a_published_key(base, trusted, tmp_path, monkeypatch,
                                                         capsys):
    pub = trusted.public_key()
    monkeypatch.setattr(signing, "trusted_keys", lambda path=None: {key_id(pub): pub})
    _write(tmp_path / "results", sign_record(_private(base), trusted))
    assert cli.main(["leaderboard", "--results", str(tmp_path / "results"),
                     "--out", str(tmp_path / "lb.md")]) == 0
    assert "[Mine](submissions/mine.py) ✓ verified" in (tmp_path / "lb.md").read_text()


def test_a_signed_public_seed_record_is_not_verified(base, trusted, tmp_path):
    _write(tmp_path / "results", sign_record(base, trusted))
    keys = [trusted.public_key()]
    text = render([rec for _, rec in load_records(tmp_path / "results", keys=keys)], keys=keys)
    assert "✓" not in text.split("\n", 3)[3] and "[spectral](baselines/spectral.py) |" in text


def test_a_record_signed_by_an_unknown_key_is_refused_naming_the_file(base, trusted, tmp_path,
                                                                      capsys):
    stranger = Ed25519PrivateKey.generate()
    path = _write(tmp_path / "results", sign_record(_private(base), stranger))
    with pytest.raises(LeaderboardError, match="not a trusted maintainer key") as exc:
        load_records(tmp_path / "results", keys=[trusted.public_key()])
    assert str(exc.value).startswith(str(path))
    # and by the published keys, which do not include the stranger's either
    _one_line_error(capsys, tmp_path / "results", tmp_path / "lb.md", path, key_id(stranger.public_key()))


def test_a_signed_record_edited_and_resealed_is_refused(base, trusted, tmp_path):
    rec = sign_record(_private(base, label="Mine"), trusted)
    rec["metrics"]["ari"], rec["metrics"]["ami"] = 0.999, 0.999
    rec = seal(rec)                    # the digest is fine again; the signature is not
    path = _write(tmp_path / "results", rec)
    assert read_record(path)["digest"] == rec["digest"]
    with pytest.raises(LeaderboardError, match="does not match the content") as exc:
        load_records(tmp_path / "results", keys=[trusted.public_key()])
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


def test_a_signature_copied_onto_another_record_is_refused(base, trusted, tmp_path):
    signed = sign_record(_private(base), trusted)
    other = seal(dict(_private(base, label="Other"), signature=signed["signature"]))
    with pytest.raises(SigningError, match="does not match the content"):
        verify_record(other, [trusted.public_key()])


def test_a_forged_signature_in_the_maintainer_s_name_is_refused(base, tmp_path, capsys):
    kid = next(iter(signing.trusted_keys()))
    rec = dict(_private(base), signature={"key": kid, "ed25519": base64.b64encode(b"\0" * 64).decode()})
    path = _write(tmp_path / "results", rec)
    _one_line_error(capsys, tmp_path / "results", tmp_path / "lb.md", path, "does not match")


@pytest.mark.parametrize("signature, needle", [
    ("deadbeef", "malformed signature"),
    ({}, "malformed signature"),
    ({"key": "0" * 16}, "malformed signature"),
    ({"key": "0" * 16, "ed25519": "AA==", "by": "me"}, "malformed signature"),
    ({"key": "XYZ", "ed25519": "AA=="}, "key id"),
    ({"key": 7, "ed25519": "AA=="}, "key id"),
    ("KEY", "not valid base64"),
    ("SHORT", "has 3 bytes, not 64"),
    ("NUMBER", "must be a base64 string"),
])
def test_malformed_signatures_are_one_line_errors_naming_the_file(base, trusted, tmp_path, capsys,
                                                                  signature, needle):
    kid = next(iter(signing.trusted_keys()))
    signature = {"KEY": {"key": kid, "ed25519": "not base64!"},
                 "SHORT": {"key": kid, "ed25519": "AAAA"},
                 "NUMBER": {"key": kid, "ed25519": 12}}.get(signature, signature) \
        if isinstance(signature, str) else signature
    path = _write(tmp_path / "results", dict(_private(base), signature=signature))
    _one_line_error(capsys, tmp_path / "results", tmp_path / "lb.md", path, needle)


def test_verified_and_unverified_rows_of_one_method_never_merge(base, trusted, tmp_path):
    results = tmp_path / "results"
    unsigned = _private(base)
    signed = sign_record(seal(dict(_private(base), seed=1)), trusted)
    _write(results, unsigned, "a.json")
    _write(results, signed, "b.json")
    keys = [trusted.public_key()]
    text = render([rec for _, rec in load_records(results, keys=keys)], keys=keys)
    rows = _section(text, "## wall — known-k")[2:]
    assert len(rows) == 2 and sum("✓ verified" in r for r in rows) == 1
    assert all(_cells(r)[-3].strip() == "1" for r in rows)           # one seed each
    summary = _section(text, "## Summary: mean rank over datasets and tracks")
    assert len(summary) == 4 and sum("✓ verified" in r for r in summary) == 1
    head = _section(text, "## Headline (known-k track; wall-unknown-k: unknown-k track)")
    assert [r for r in head if r.startswith("| Mine")] == [
        "| Mine | 1.000 ◆ |", "| Mine ✓ | 1.000 ◆ |"]               # one seed: the mean alone


# -- markdown injection ------------------------------------------------------------------------
EVIL = "x | 1.000 |\n| [evil](http://x) | <img src=x> |"


def test_hostile_strings_in_a_record_stay_inside_their_table_cells(base, tmp_path):
    results = tmp_path / "results"
    rec = copy.deepcopy(base)
    rec["method"].update(name="evil.py:Evil", label="Evil\r\n| fake | 1.000 |**bold**_x_`code`#",
                         params={"note": EVIL, EVIL: 1, "list": [EVIL]},
                         code="javascript:alert(1)//.py")
    rec["versions"]["smcbench"] = "0.1.0 | <script>alert(1)</script>"
    rec["date"] = "2026-12-14\n| www.evil.example | https://evil.example/x |\u202e"
    _write(results, seal({k: v for k, v in rec.items() if k != "digest"}), "evil.json")
    _write(results, base, "good.json")
    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- leaderboard:start -->\n<!-- leaderboard:end -->\n")
    text = write_leaderboard(results, tmp_path / "lb.md", readme=readme)
    for table in ("## wall — known-k", "## Summary: mean rank over datasets and tracks",
                  "## Headline (known-k track; wall-unknown-k: unknown-k track)"):
        lines = _section(text, table)
        width = len(_cells(lines[0]))
        assert all(len(_cells(line)) == width for line in lines), table
        if table.startswith("## Headline"):             # its last row: each dataset's mark
            assert lines[-1].startswith("| certification | "), lines[-1]
            lines = lines[:-1]
        assert len(lines) == 4, table                   # header, rule, one row per method
        evil = [line for line in lines if "Evil" in line]
        assert len(evil) == 1, table
        assert not _unescaped(evil[0], "[]<>`*_#&~"), evil[0]
        assert "://" not in evil[0].replace("\\://", "") and "www." not in evil[0]
    block = readme.read_text().split("<!-- leaderboard:start -->\n")[1].split("\n<!-- leaderboard:end")[0]
    head, *rest = block.split("\n\n")          # the headline table, then the certification's
    lines = head.split("\n")
    assert lines[-1].startswith("| certification | "), lines[-1]
    lines = lines[:-1]
    assert len(lines) == 4 and all(len(_cells(line)) == len(_cells(lines[0])) for line in lines)
    for part in rest:                             # every other table keeps its columns too
        rows = [line for line in part.split("\n") if line.startswith("|")]
        assert all(len(_cells(line)) == len(_cells(rows[0])) for line in rows), part
    assert "\u202e" not in text and "\r" not in text
    assert text.count("\n## ") + text.count("\n### ") == text.count("\n#")   # no forged headings


@pytest.mark.parametrize("code, linked", [
    ("submissions/mine.py", True), ("baselines/spectral.py", True), ("a_b/c-d.e.py", True),
    ("../outside.py", False), ("/etc/passwd.py", False), ("javascript:alert(1)//.py", False),
    ("x.py)(http://evil", False), ("http://evil.example/x.py", False), ("a b.py", False),
    ("mine.pyc", False), ("", False), ("-x.py", False), ("a/../../b.py", False),
])
def test_a_method_links_to_its_code_only_for_a_plain_relative_path(base, tmp_path, code, linked):
    _write(tmp_path / "results", seal({k: v for k, v in _private(base, code=code).items()
                                       if k != "digest"}))
    text = render([rec for _, rec in load_records(tmp_path / "results")])
    row, = _section(text, "## wall — known-k")[2:]
    assert plain_code_path(code) is linked
    assert (f"[Mine]({code})" in row) is linked and ("](" in row) is linked


def test_md_cell_makes_one_inert_line():
    out = md_cell(EVIL)
    assert "\n" not in out and len(_cells(f"| {out} |")) == 1
    assert not _unescaped(out, "|[]<>")


# -- malformed records sealed to look valid ----------------------------------------------------
MUTATIONS = [
    (("method",), "spectral", "'method'"),
    (("method", "name"), 3, "'method.name'"),
    (("method", "label"), None, "'method.label'"),
    (("method", "params"), ["a=1"], "'method.params'"),
    (("method", "reference"), "no", "'method.reference'"),
    (("method", "code"), 1, "'method.code'"),
    (("method", "code_sha256"), DELETE, "'method.code_sha256'"),
    (("dataset",), ["wall"], "'dataset'"),
    (("dataset", "name"), 7, "'dataset.name'"),
    (("dataset", "name"), "../../tmp/evil", "unknown dataset"),
    (("dataset", "version"), 1, "'dataset.version'"),
    (("dataset", "content_sha256"), None, "'dataset.content_sha256'"),
    (("dataset", "private_seed"), "123", "'dataset.private_seed'"),
    (("dataset", "private_seed"), True, "'dataset.private_seed'"),
    (("dataset", "private_seed"), 1.5, "'dataset.private_seed'"),
    (("dataset", "private_seed"), DELETE, "'dataset.private_seed'"),
    (("dataset", "overrides"), ["p_env"], "'dataset.overrides'"),
    (("track",), "both", "'track'"),
    (("seed",), 0.0, "'seed'"),
    (("seed",), True, "'seed'"),
    (("seed",), -1, "'seed'"),
    (("seed",), "0", "'seed'"),
    (("status",), "fine", "'status'"),
    (("metrics",), [0.5], "'metrics'"),
    (("metrics", "ari"), "1.0", "'metrics.ari'"),
    (("metrics", "ami"), True, "'metrics.ami'"),
    (("metrics", "nll_nats"), [2.0], "'metrics.nll_nats'"),
    (("metrics", "bits_gained"), {"x": 1}, "'metrics.bits_gained'"),
    (("timing",), DELETE, "'timing'"),
    (("timing",), [], "'timing'"),
    (("timing", "fit_s"), "fast", "'timing.fit_s'"),
    (("versions",), "0.1.0", "'versions'"),
    (("versions", "numpy"), 2, "'versions.numpy'"),
    (("versions", "smcbench"), DELETE, "'versions.smcbench'"),
    (("date",), 20261214, "'date'"),
    (("date",), DELETE, "'date'"),
    (("n_contingencies",), "15", "'n_contingencies'"),
    (("error",), "boom", "'error'"),
]


@pytest.mark.parametrize("field, value, needle", MUTATIONS,
                         ids=[f"{'.'.join(f)}={'DELETE' if v is DELETE else repr(v)}"
                              for f, v, _ in MUTATIONS])
def test_a_malformed_resealed_record_is_one_line_naming_the_file_and_field(base, tmp_path, capsys,
                                                                           field, value, needle):
    results = tmp_path / "results"
    _write(results, base, "good.json")
    rec = copy.deepcopy(base)
    obj = rec
    for f in field[:-1]:
        obj = obj[f]
    if value is DELETE:
        del obj[field[-1]]
    else:
        obj[field[-1]] = value
    path = _write(results, seal({k: v for k, v in rec.items() if k != "digest"}), "bad.json")
    assert read_record(path)                     # the digest is valid: only the types are wrong
    _one_line_error(capsys, results, tmp_path / "leaderboard.md", path, needle)


# -- keys ----------------------------------------------------------------------------------------
def test_generate_key_writes_a_private_pem_once(tmp_path):
    path = tmp_path / "cfg" / "k.pem"
    pub = signing.generate_key(path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert path.read_bytes().startswith(b"-----BEGIN PRIVATE KEY-----")
    assert key_id(signing.load_private_key(path).public_key()) == key_id(pub)
    before = path.read_bytes()
    with pytest.raises(SigningError, match="already exists") as exc:
        signing.generate_key(path)
    assert str(path) in str(exc.value) and path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["k.pem"]


def test_load_private_key_gives_one_line_errors_naming_the_file(tmp_path):
    other = ec.generate_private_key(ec.SECP256R1()).private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    locked = Ed25519PrivateKey.generate().private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.BestAvailableEncryption(b"secret"))
    for name, data, needle in [("missing.pem", None, "cannot read"), ("junk.pem", b"junk", "not a PEM"),
                               ("ec.pem", other, "not an Ed25519"), ("locked.pem", locked, "encrypted")]:
        path = tmp_path / name
        if data is not None:
            path.write_bytes(data)
        with pytest.raises(SigningError, match=needle) as exc:
            signing.load_private_key(path)
        assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


def test_keygen_prints_the_entry_for_maintainers_json(tmp_path, capsys):
    path = tmp_path / "maintainer.pem"
    assert cli.main(["keygen", "--out", str(path), "--name", "A. Maintainer"]) == 0
    entry = json.loads(capsys.readouterr().out)
    assert entry["id"] == key_id(signing.load_private_key(path).public_key())
    assert entry["name"] == "A. Maintainer" and set(entry) == {"id", "ed25519_public", "name", "since"}
    keys_file = tmp_path / "maintainers.json"
    keys_file.write_text(json.dumps([entry]))
    assert list(signing.trusted_keys(keys_file)) == [entry["id"]]
    assert cli.main(["keygen", "--out", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "already exists" in err


def test_the_published_maintainer_keys_are_well_formed_and_others_refused(tmp_path):
    keys = signing.trusted_keys()
    assert keys and all(key_id(k) == kid for kid, k in keys.items())
    entry = json.loads(signing.KEYS_FILE.read_text())[0]
    for bad, needle in [({**entry, "id": "0" * 16}, "is not the key's id"),
                        ({**entry, "ed25519_public": "AAAA"}, "has 3 bytes"),
                        ({"id": entry["id"]}, "must be an object")]:
        path = tmp_path / "keys.json"
        path.write_text(json.dumps([bad]))
        with pytest.raises(SigningError, match=needle) as exc:
            signing.trusted_keys(path)
        assert str(exc.value).startswith(str(path))


def test_signing_keeps_the_digest_and_needs_a_sealed_record(base, trusted):
    signed = sign_record(base, trusted)
    assert signed["digest"] == base["digest"] == seal(signed)["digest"]
    assert verify_record(signed, [trusted.public_key()]) == key_id(trusted.public_key())
    assert verify_record(base) is None                  # committed records are unsigned
    with pytest.raises(RecordError, match="not sealed"):
        sign_record(dict(base, seed=3), trusted)
    with pytest.raises(RecordError, match="not sealed"):
        sign_record({k: v for k, v in base.items() if k != "digest"}, trusted)
