"""The README and the docs cannot drift: links resolve, cited files exist, Python blocks run.

- Every relative link and image in a Markdown file of the repository
  resolves to a file, and an anchor into a Markdown file names one of its
  headings.
- No file of the repository (code, tests, docs, MJCF, YAML) cites a path
  under one of the repository's folders that the repository does not hold,
  or the working notes that live outside it.
- Every ```python block of the README and of ``docs/`` runs. A block must be
  self-contained (its own imports): each runs in a fresh namespace. A block
  that flies long episodes is preceded by ``<!-- docs-test: slow -->`` and
  runs with ``-m slow``; a block not meant to run is fenced as something
  other than ``python``.

The strict site build itself (``mkdocs build --strict``) runs in ``.ci/run``.
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIPPED_DIRS = {
    ".git",
    ".venv",
    ".ci-venv",
    "site",
    "build",
    "dist",
    "out",
    "runs",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    "node_modules",
}
TEXT_SUFFIXES = {".py", ".md", ".xml", ".yml", ".yaml", ".toml", ".json", ".txt", ".cfg", ".csv"}
# Folders of the repository whose files the code and docs cite by path.
CITED_ROOTS = ("docs", "perch_gym", "baselines", "train", "envs_assets", "tests", ".ci")
CITED_SUFFIXES = ("md", "py", "xml", "yml", "yaml", "json", "png", "csv", "toml", "zip", "pkl", "txt")
# The project's working notes are kept outside the repository: nothing may send a reader there.
OUTSIDE_NOTES = re.compile(r"\b(?:PHYSICS|DESIGN|STYLE|ROADMAP)\.md\b")
CITED_PATH = re.compile(
    r"(?<![\w./-])((?:"
    + "|".join(re.escape(r) for r in CITED_ROOTS)
    + r")/[\w./-]*?\.(?:"
    + "|".join(CITED_SUFFIXES)
    + r"))(?![\w/])"
)
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HTML_SRC = re.compile(r"""\b(?:src|href)=["']([^"']+)["']""")
FENCE = re.compile(r"^(```+|~~~+)[ \t]*([\w+-]*)[^\n]*\n(.*?)^\1[ \t]*$", re.M | re.S)
SLOW_MARK = "<!-- docs-test: slow -->"


def repo_files(suffixes: set[str]) -> list[Path]:
    """Files of the checkout with one of ``suffixes`` (plus ``.ci/run``), build and venv folders left out."""
    found = []
    for path in ROOT.rglob("*"):
        parts = path.relative_to(ROOT).parts
        if any(part in SKIPPED_DIRS or part.endswith(".egg-info") for part in parts[:-1]):
            continue
        if path.is_file() and (path.suffix in suffixes or parts == (".ci", "run")):
            found.append(path)
    return sorted(found)


MARKDOWN_FILES = repo_files({".md"})
DOC_PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))


def rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def without_fences(text: str) -> str:
    """Markdown with its fenced blocks blanked (line count kept)."""
    return FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)


def without_code(text: str) -> str:
    """Markdown with fenced blocks and inline code spans blanked (links there are examples, not links)."""
    return re.sub(r"`[^`\n]*`", "``", without_fences(text))


def slugs(markdown: str) -> set[str]:
    """Anchors of the headings, as Python-Markdown's toc and GitHub spell them."""
    found = set()
    for heading in re.findall(r"^#{1,6}[ \t]+(.+?)[ \t]*#*[ \t]*$", without_fences(markdown), re.M):
        # Emphasis marks go; an underscore inside a word (T_min) stays, as both spell it.
        heading = re.sub(r"[`*]|(?<!\w)_+|_+(?!\w)|\[([^\]]*)\]\([^)]*\)", r"\1", heading).strip()
        ascii_text = unicodedata.normalize("NFKD", heading).encode("ascii", "ignore").decode()
        found.add(re.sub(r"[-\s]+", "-", re.sub(r"[^\w\s-]", "", ascii_text).strip().lower()))
        found.add(re.sub(r"\s", "-", re.sub(r"[^\w\s-]", "", heading.lower())))
    return found


def local_targets(markdown: str) -> list[str]:
    text = without_code(markdown)
    targets = LINK.findall(text) + HTML_SRC.findall(text)
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I)]


@pytest.mark.parametrize("page", MARKDOWN_FILES, ids=rel)
def test_relative_links_and_images_resolve(page: Path) -> None:
    broken = []
    for target in local_targets(page.read_text(encoding="utf-8")):
        path_part, _, anchor = target.partition("#")
        path = (page.parent / path_part).resolve() if path_part else page
        if not path.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and path.suffix == ".md" and anchor not in slugs(path.read_text(encoding="utf-8")):
            broken.append(f"{target} (no heading #{anchor} in {rel(path)})")
    assert not broken, f"{rel(page)}: broken links: {broken}"


def test_link_checker_finds_links_anchors_and_breakage(tmp_path: Path) -> None:
    page = "# A page\n\n## Some `code` heading\n\n[x](other.md) ![y](pic.png) [ok](#a-page) `[no](code.md)`\n"
    assert local_targets(page) == ["other.md", "pic.png", "#a-page"]
    assert {"a-page", "some-code-heading"} <= slugs(page)
    assert "t_min-t_perch" in slugs("## T_min, T_perch\n") and "a-b" in slugs("## _a_ b\n")
    assert local_targets("[web](https://example.org) [mail](mailto:a@b.c)") == []


def cited_paths(text: str) -> list[str]:
    return CITED_PATH.findall(text)


def test_cited_path_pattern() -> None:
    text = "see docs/physics.md, `perch_gym/params.py` and (envs_assets/scene.xml); not site/docs/x.md"
    assert cited_paths(text) == ["docs/physics.md", "perch_gym/params.py", "envs_assets/scene.xml"]
    assert cited_paths("train/hyperparams/<algo>.yml and runs/x/model.zip") == []
    assert OUTSIDE_NOTES.search("as in " + "PHYSICS" + ".md says")


@pytest.mark.parametrize("path", repo_files(TEXT_SUFFIXES), ids=rel)
def test_no_file_cites_a_path_the_repository_lacks(path: Path) -> None:
    text = path.read_text(encoding="utf-8", errors="replace")
    notes = sorted(set(OUTSIDE_NOTES.findall(text)))
    assert not notes, f"{rel(path)} cites notes that are not in the repository: {notes}"
    missing = sorted({p for p in cited_paths(text) if not (ROOT / p).exists()})
    assert not missing, f"{rel(path)} cites files the repository does not hold: {missing}"


def python_blocks_in(text: str) -> list[tuple[int, str, bool]]:
    """The ```python blocks of a page: (line of the fence, code, marked slow)."""
    blocks = []
    for match in FENCE.finditer(text):
        if match.group(2) == "python":
            line = text.count("\n", 0, match.start()) + 1
            blocks.append((line, match.group(3), text[: match.start()].rstrip().endswith(SLOW_MARK)))
    return blocks


def python_blocks() -> list[pytest.param]:
    """Every ```python block of the README and docs/, as (page, line, code), slow ones marked."""
    params = []
    for page in DOC_PAGES:
        for line, code, slow in python_blocks_in(page.read_text(encoding="utf-8")):
            marks = [pytest.mark.slow] if slow else []
            params.append(pytest.param(page, line, code, marks=marks, id=f"{rel(page)}:{line}"))
    return params


def test_block_finder_takes_python_fences_and_their_slow_mark() -> None:
    page = (
        "text\n\n```python\nx = 1\n```\n\n```bash\nls\n```\n\n"
        + SLOW_MARK
        + "\n```python\nlong_episode()\n```\n"
    )
    assert python_blocks_in(page) == [(3, "x = 1\n", False), (12, "long_episode()\n", True)]


def test_there_are_python_blocks_to_run() -> None:
    pages = {rel(p.values[0]) for p in python_blocks()}
    assert {"README.md", "docs/environments.md", "docs/scripted.md"} <= pages


@pytest.mark.parametrize(("page", "line", "code"), python_blocks())
def test_python_block_runs(page: Path, line: int, code: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # whatever a block writes lands in a scratch folder
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))  # Minari datasets too
    # Padding keeps the block's line numbers in a traceback those of the page.
    compiled = compile("\n" * line + code, f"{rel(page)}", "exec")
    exec(compiled, {"__name__": "__docs_block__"})


def test_the_cards_page_includes_every_shipped_card() -> None:
    """Each ``train/policies/<name>.md`` is included, once, by docs/training/cards.md."""
    page = (ROOT / "docs" / "training" / "cards.md").read_text(encoding="utf-8")
    included = re.findall(r'^--8<-- "train/policies/([^"]+)\.md"$', page, flags=re.MULTILINE)
    shipped = sorted(p.stem for p in (ROOT / "train" / "policies").glob("*.md"))
    assert shipped and sorted(included) == shipped


def test_sphinx_roles_become_inline_code_on_the_site() -> None:
    """The griffe extension the API pages use: each role shown as code of its target."""
    import importlib.util

    pytest.importorskip("griffe")  # the docs extra
    spec = importlib.util.spec_from_file_location("package_dir", ROOT / "docs" / "_griffe" / "package_dir.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = (
        "See :func:`perch_gym.policies.load_policy`, :class:`~perch_gym.sb3.memory.VehicleMemory`, :data:`X`."
    )
    assert module.plain_roles(text) == "See `perch_gym.policies.load_policy`, `VehicleMemory`, `X`."
    assert "SphinxRolesExtension" in (ROOT / "mkdocs.yml").read_text()


SNIPPETS = ROOT / "docs" / "_snippets"


def included_snippets(text: str) -> list[str]:
    return re.findall(r'^--8<-- "docs/_snippets/([^"]+)"$', text, flags=re.MULTILINE)


def test_included_snippets_exist_and_hold_no_relative_links() -> None:
    """A snippet is included by path; a relative link in it would resolve from each page differently."""
    used = {name for page in DOC_PAGES for name in included_snippets(page.read_text(encoding="utf-8"))}
    assert {"first-run.md", "machine-speed.md"} <= used
    for name in sorted(used):
        assert (SNIPPETS / name).is_file(), f"docs/_snippets/{name} is included but missing"
        links = local_targets((SNIPPETS / name).read_text(encoding="utf-8"))
        assert not links, f"docs/_snippets/{name} holds relative links: {links}"


def test_the_readme_states_the_set_up_timing_word_for_word_as_the_snippet() -> None:
    """The README cannot include files: its set-up timing must be docs/_snippets/first-run.md's text."""

    def words(text: str) -> str:
        return " ".join(text.split())

    assert words((SNIPPETS / "first-run.md").read_text(encoding="utf-8")) in words(
        (ROOT / "README.md").read_text(encoding="utf-8")
    )


def shown_as(shown: str, value: float) -> bool:
    """``shown`` is ``value`` rounded to the decimals ``shown`` has."""
    decimals = len(shown.partition(".")[2])
    return f"{value:.{decimals}f}" == shown


def test_shown_as_rounds_to_the_digits_shown() -> None:
    assert shown_as("24.6", 1478.8 / 60) and shown_as("406", 405.6) and shown_as("0.37", 0.369822)
    assert not shown_as("36.2", 2175.8 / 60)


def test_the_shipped_policies_table_is_the_cards() -> None:
    """Every figure of docs/_snippets/shipped-policies.md is its card's, rounded to the digits shown."""
    import json

    rows = [
        line
        for line in (SNIPPETS / "shipped-policies.md").read_text(encoding="utf-8").splitlines()
        if line.startswith("| `")
    ]
    names = [re.match(r"\| `([^`]+)`", row).group(1) for row in rows]
    assert sorted(names) == sorted(p.stem for p in (ROOT / "train" / "policies").glob("*.json"))
    for name, row in zip(names, rows):
        card = json.loads((ROOT / "train" / "policies" / f"{name}.json").read_text(encoding="utf-8"))
        evaluation = card["evaluation"]
        cells = [cell.strip() for cell in row.strip("|").split("|")]
        steps, clock, success, crashes, power = cells[2:7]
        assert shown_as(re.match(r"([\d.]+) M", steps).group(1), card["timesteps"] / 1e6), (name, steps)
        minutes = re.findall(r"([\d.]+) min", clock)
        assert shown_as(minutes[0], card["wall_clock_s"] / 60), (name, clock)
        if len(minutes) > 1:
            assert shown_as(minutes[1], card["wall_clock_with_source_s"] / 60), (name, clock)
        rate, low, high = re.match(r"\**(\d+)%\** \((?:95% Wilson )?(\d+)–(\d+)%\)", success).groups()
        assert shown_as(rate, 100 * evaluation["success_rate"]), (name, success)
        ci_low, ci_high = evaluation["success_ci95"]
        assert shown_as(low, 100 * ci_low) and shown_as(high, 100 * ci_high), (name, success)
        more = re.findall(r"(\d+)%", success.partition(";")[2])
        later = ("evaluation_second_seed_set", "evaluation_third_seed_set")
        sets = [card[k]["success_rate"] for k in later if k in card]
        assert len(more) == len(sets), (name, success)
        assert all(shown_as(m, 100 * s) for m, s in zip(more, sets)), (name, success)
        assert shown_as(crashes.rstrip("%"), 100 * evaluation["crash_rate"]), (name, crashes)
        perched, hover = re.match(r"(\d+) W / (\d+) W", power).groups()
        assert shown_as(perched, evaluation["mean_perched_power_w"]), (name, power)
        assert shown_as(hover, evaluation["hover_power_w"]), (name, power)
