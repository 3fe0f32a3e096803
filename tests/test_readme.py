"""The README stands alone (issue 20, item 5): a fresh clone has no `shared/` folder, so neither
the README nor the docs may send a reader there; the README cites the reference paper in full,
keeps the two Quick start commands, stays short, and every file it links or shows exists (the
pictures small enough for a repository)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: What users read beside the README: the docs and the notes on the kept results and pipelines.
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "results" / "README.md", ROOT / "pipelines" / "README.md"]


def _prose(text: str) -> str:
    """The text without code spans and blocks (which quote commands and messages as they are)."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`]*`", "", text)


def test_neither_the_readme_nor_the_docs_point_to_shared():
    assert DOCS, "docs/*.md not found"
    for path in [README, *DOCS]:
        assert "shared/" not in path.read_text(encoding="utf-8"), path


def test_the_readme_cites_the_reference_paper_in_full_and_never_calls_it_the_seed():
    text = README.read_text(encoding="utf-8")
    flat = " ".join(text.split())
    for part in ("Rosić, Kolarević, Savić, Đorđević, Kapor",
                 '"Numerical modelling of supercritical flow in circular conduit bends using SPH method"',
                 "Journal of Hydrodynamics", "doi:10.1016/S1001-6058(16)60744-8"):
        assert part in flat, part
    assert not re.search(r"\bseed\b", _prose(text), re.IGNORECASE)
    for path in DOCS:
        if path.name != "run_file_schema.md":  # the schema's wording is another engineer's file
            assert not re.search(r"\bseed\b", _prose(path.read_text(encoding="utf-8")), re.IGNORECASE), path


def test_the_quick_start_commands_are_there_and_the_readme_is_short():
    text = README.read_text(encoding="utf-8")
    assert "python -m pip install -e '.[test]' && sphflow pipeline quick" in text
    assert "python -m pip install -e '.[test]' && python -m pytest" in text
    assert len(text.splitlines()) <= 140


def test_every_linked_file_exists_and_the_pictures_are_small():
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#]+)\)", text) + re.findall(r'<img src="([^"]+)"', text)
    local = [link for link in links if "://" not in link]
    assert local
    for link in local:
        assert (ROOT / link).exists(), link
    pictures = [link for link in local if link.endswith(".png")]
    assert {"docs/report_quick.png", "docs/onset_map_quick.png"} <= set(pictures)
    for link in pictures:
        data = (ROOT / link).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 500_000, link


def test_the_code_and_the_study_files_never_send_a_user_to_shared_nor_call_the_paper_the_seed():
    """What a user reads besides the README: docstrings, help texts, the study and pipeline files
    (their titles and descriptions reach the reports). "seed" as a random seed stays allowed."""
    files = [*(ROOT / "sphflow").rglob("*.py"), *(ROOT / "studies").rglob("*.toml"),
             *(ROOT / "pipelines").rglob("*.py"), *(ROOT / "pipelines").rglob("*.toml")]
    assert len(files) > 50, "the package and study files not found"
    paper_called_seed = re.compile(r"\b(the|a) seed\b|\bseed(?:'s)? (?:Eqs?|Figs?|Tables?|sections?)\b|\(seed[:)]",
                                   re.IGNORECASE)
    for path in files:
        text = path.read_text(encoding="utf-8")
        assert "shared/" not in text, path
        assert not paper_called_seed.search(text), (path, paper_called_seed.search(text).group(0))
