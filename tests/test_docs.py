"""The documentation site (mkdocs.yml, docs/; docs/index.md "How this site is built"): the
generated reference pages are up to date, the strict build passes (a broken link, anchor,
nav entry or API reference fails it), and the README stays a front page whose links land."""

import importlib.util
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"
SCENARIO_FIELDS = DOCS / "reference" / "scenario-fields.md"
TEST_COMMAND = ('python3 -m venv .venv && .venv/bin/pip install -q -e ".[test,robots]" '
                '&& .venv/bin/python -m pytest')
RUN_COMMAND = ("python3 -m venv .venv && .venv/bin/pip install -q -e . "
               "&& .venv/bin/python scripts/run_experiment.py")


def gen_reference():
    spec = importlib.util.spec_from_file_location("gen_reference", DOCS / "gen_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MISSING_FIELDS = (f"{SCENARIO_FIELDS.relative_to(ROOT)} is missing: it is generated from the "
                  "scenario's field declarations by `python -m diagrams.scenario.reference --write` "
                  "(diagrams/scenario/reference.py); mkdocs.yml's nav names it, so the strict docs "
                  "build fails until it exists")


def test_the_log_keys_page_is_generated_from_LOG_KEYS_DOC():
    from diagrams.apps.run import LOG_KEYS_DOC

    g = gen_reference()
    page = g.LOG_KEYS_PAGE.read_text()
    assert page == g.render_log_keys_page(page, g.log_keys_table(LOG_KEYS_DOC)), (
        "docs/reference/log-keys.md is out of date: python docs/gen_reference.py --write")
    for key in LOG_KEYS_DOC:
        assert f"| `{key}` |" in page


def test_the_generated_table_escapes_what_would_break_it():
    table = gen_reference().log_keys_table({"a": "sum of |f|\n over  contacts"})
    assert table.splitlines()[-1] == "| `a` | sum of \\|f\\| over contacts |"


def test_the_scenario_field_reference_exists():
    assert SCENARIO_FIELDS.exists(), MISSING_FIELDS


def test_the_docs_build_strictly(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs toolchain is in the [test] extra")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")  # the theme's banner, not our warning
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "--site-dir", str(site)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    hint = "" if SCENARIO_FIELDS.exists() else MISSING_FIELDS + "\n"
    assert proc.returncode == 0, f"{hint}mkdocs build --strict failed:\n{out}"
    assert not re.search(r"^(WARNING|ERROR)\b", out, flags=re.M), out
    # every page of the nav was written, the generated ones with their content
    for page, words in {"index.html": ["How this site is built"],
                        "tutorial.html": ["add_experiment", "TorqueNorm"],
                        "use-from-python.html": ["splices"],
                        "architecture.html": ["Package map", "Equations to code",
                                              "diagram_controller.svg"],
                        "reference/log-keys.html": ["interaction_force_measured",
                                                    "interaction_force_settling_s"],
                        "reference/api-diagrams.html": ["add_experiment", "Experiment"],
                        "reference/api-systems.html": ["ObjectImpedanceController"],
                        "reference/api-math.html": ["object_acceleration"]}.items():
        html = (site / page).read_text()
        for word in words:
            assert word in html, (page, word)
    assert not (ROOT / ".cache").exists()  # mkdocs-jupyter's cache is off (mkdocs.yml)


def test_the_readme_is_a_front_page():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    for heading in ["## Two commands", "## Results at a glance (Section VII)",
                    "## Where to go next", "## Dependencies"]:
        assert f"\n{heading}\n" in text, heading
    for command in (RUN_COMMAND, TEST_COMMAND):
        assert command in text
        assert command in (DOCS / "getting-started.md").read_text()
    # CI runs exactly the README's test command
    assert TEST_COMMAND in (ROOT / ".ci" / "run").read_text()
    for words in ["mkdocs", "mkdocstrings", "mkdocs-jupyter", "mkdocs-material"]:
        assert words in text


def slugs(markdown_text: str) -> set:
    """The anchors MkDocs (Python-Markdown's toc) gives the headings of a page."""
    from markdown.extensions.toc import slugify

    text = re.sub(r"```.*?```", "", markdown_text, flags=re.S)
    return {slugify(re.sub(r"[`*]", "", h), "-")
            for h in re.findall(r"^#{1,6} (.+?)\s*$", text, flags=re.M)}


def test_the_readme_links_land():
    """Every relative link and image of the README names a file of the repository and, with
    an #anchor into a docs page, one of its headings; the committed figures stay small."""
    pytest.importorskip("markdown", reason="installed with mkdocs ([test] extra)")
    links = re.findall(r"\]\(([^)\s]+)\)", README.read_text())
    relative = [link for link in links if not re.match(r"[a-z]+://", link)]
    assert len(relative) >= 10
    for link in relative:
        path, _, anchor = link.partition("#")
        target = ROOT / path
        assert target.exists(), MISSING_FIELDS if target == SCENARIO_FIELDS else link
        if anchor:
            assert anchor in slugs(target.read_text()), link
        if target.suffix == ".png":
            assert target.stat().st_size < 200_000, link


def test_the_package_map_names_every_module():
    """docs/architecture.md "Package map" describes each module of diagrams/ and systems/ by
    its job: a new module gets a row (or a place in its subpackage's row)."""
    text = (DOCS / "architecture.md").read_text()
    section = text.split("\n## Package map\n", 1)[1].split("\n## ", 1)[0]
    modules = [p for package in ("diagrams", "systems") for p in (ROOT / package).rglob("*.py")
               if p.name != "__init__.py" and "__pycache__" not in p.parts]
    assert len(modules) > 40
    missing = [str(p.relative_to(ROOT)) for p in modules if f"`{p.stem}`" not in section]
    assert not missing, f"not in docs/architecture.md's package map: {missing}"


def test_cited_docs_sections_exist():
    """A comment or docstring that cites a docs page's section (``docs/<page>.md "Title"``)
    names a heading of that page (the title, or the start of it): sections moved out of
    the README must not leave citations of places that are gone."""
    cite = re.compile(r'docs/([\w./-]+\.md) \\?"([^"\\]+)\\?"')
    heading = re.compile(r"^#+ (.+)$", re.M)
    files = [p for d in ["systems", "diagrams", "scripts", "tests", "scenarios", "models"]
             for p in (ROOT / d).rglob("*") if p.suffix in {".py", ".yaml"}]
    seen, bad = 0, []
    for path in files:
        # one line of text: comment markers and line breaks inside a citation removed
        text = re.sub(r"\s*\n\s*(#\s*)?", " ", path.read_text())
        for page, title in cite.findall(text):
            seen += 1
            target = DOCS / page
            titles = heading.findall(target.read_text()) if target.is_file() else []
            if not any(t.startswith(title) for t in titles):
                bad.append(f"{path.relative_to(ROOT)}: docs/{page} \"{title}\"")
    assert seen >= 20, seen  # the citations are there to check
    assert not bad, "\n".join(bad)
