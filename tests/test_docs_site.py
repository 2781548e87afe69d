"""The documentation site (docs/, ``make docs``): its generated pages against the code, the release files, the
built site's links, and the site in a browser.

The generator tests call docs/_ext/uwdocs directly and need no build. The tests of the built site share one
build, made the way ``make docs`` makes it (``sphinx -W --keep-going -E``: warnings are errors) into a temporary
folder, once per test session even under pytest-xdist (the first worker builds, the others wait for it); with
``UWMANIP_DOCS_HTML`` set to a built site (CI sets it to ``make docs``'s output, built just before) they use that
instead. The browser test drives the system's chromium (Debian's ``chromium`` package) through Playwright, over a
file server on 127.0.0.1; without chromium or Playwright it skips and says which is missing.
"""

from __future__ import annotations

import dataclasses
import fcntl
import functools
import hashlib
import html.parser
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import tomllib
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import gymnasium as gym
import numpy as np
import pytest

import uwmanip_gym
from uwmanip_gym import registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

from uwdocs import docstrings, envpages, pages  # noqa: E402

SPHINX_ARGS = ("-W", "--keep-going", "-E", "-q", "-b", "html")      # the Makefile's docs target


# ---- the generated pages against the code ---------------------------------------------------------------------
def test_env_pages_are_exactly_the_registered_ids():
    """One page per env id of the registry, none for anything else; the index's table lists the same ids."""
    assert set(pages.env_pages()) == {envpages.page_name(i) for i in registry.env_ids()}
    table = pages.env_table("", "envs/index.md")
    assert re.findall(r"^\| \[([^\]]+)\]", table, re.M) == list(registry.env_ids())


@pytest.mark.parametrize("env_id", registry.env_ids())
def test_argument_table_is_the_signature(env_id):
    """The arguments on an env page are the entry point's signature: names in order, annotations, defaults, and
    the values the id sets are its registered kwargs."""
    cls = envpages.entry_class(env_id)
    params = list(inspect.signature(cls).parameters.values())
    rows = envpages.arguments(env_id)
    assert [r.name.lstrip("*") for r in rows] == [p.name for p in params]
    for row, p in zip(rows, params):
        written = p.annotation
        if not isinstance(written, str):
            written = "" if written is inspect.Parameter.empty else inspect.formatannotation(written)
        assert row.annotation == written
        if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            assert row.default == ("required" if p.default is p.empty else repr(p.default))
    set_by_id = gym.spec(env_id).kwargs
    assert {r.name: r.value for r in rows if r.value is not None} == {k: repr(v) for k, v in set_by_id.items()}
    page = envpages.env_page(env_id)
    for row in rows:
        assert f"| `{row.name}` |" in page


@pytest.mark.parametrize("env_id", registry.env_ids())
def test_env_page_shows_the_env_as_made(env_id):
    """Spaces, episode length and info keys on the page are those of gym.make(env_id)."""
    page = envpages.env_page(env_id, envpages.clip_of(env_id))
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    steps = env.spec.max_episode_steps
    env.close()
    assert f"`{env.action_space}`" in page and f"`{env.observation_space}`" in page
    assert f"truncated after {steps} steps" in page
    for key in info:
        assert f"| `{key}` |" in page
    for section in ("Description", "Action Space", "Observation Space", "Rewards", "Episode End", "Arguments",
                    "Info", "Version History"):
        assert f"\n## {section}\n" in page
    assert f"../figures/envs/{env_id}.gif" in page


def test_every_env_id_has_a_committed_clip():
    """scripts/env_clips.py wrote a clip for every registered id, and its manifest names no other id."""
    manifest = json.loads(envpages.CLIP_MANIFEST.read_text())
    assert set(manifest) == set(registry.env_ids()), "run python scripts/env_clips.py and commit docs/figures/envs"
    for env_id in registry.env_ids():
        clip = envpages.clip_of(env_id)
        assert clip is not None and clip.file.read_bytes()[:4] == b"GIF8"


class _ToyEnv(gym.Env):
    """## Description

    A toy env of another robot, as a second env class would be: no obs_layout, no torque limits.

    ## Rewards

    Always zero.

    ## Custom Notes

    A section Gymnasium's layout does not have.

    Args:
        n_joints: how many joints the arm has.
        gain, scale: two numbers, described together
            over two lines.
    """

    def __init__(self, n_joints: int = 4, gain: float = 1.5, scale=(1, 2), *, render_mode: str | None = None,
                 **extra):
        self.action_space = gym.spaces.Box(-2.0, 2.0, (n_joints,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2 * n_joints,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape), {"t": 0.0}

    def step(self, action):
        return np.zeros(self.observation_space.shape), 0.0, False, True, {"t": 0.1, "tip": np.zeros(3)}


@pytest.fixture
def toy_robot(monkeypatch):
    """A second robot with a task of its own and another env class, registered for the test only."""
    env_id = "UWManip-DocsToy-Track-v0"
    robot = registry.Robot("docs-toy", "a toy arm", registry.ROBOTS["paper-arm"].params,
                           entry_point=f"{__name__}:_ToyEnv", vector_entry_point="", source="this test")
    paper = registry.task("UWManip-Track-v0")
    entry = dataclasses.replace(paper, env_id=env_id, robot="docs-toy", claims=(), figures=(),
                                kwargs={"n_joints": 5})
    monkeypatch.setitem(registry.ROBOTS, "docs-toy", robot)
    monkeypatch.setattr(registry, "TASKS", registry.TASKS + (entry,))
    monkeypatch.setitem(registry._BY_ID, env_id, entry)
    gym.register(env_id, entry_point=_ToyEnv, kwargs={"n_joints": 5})
    yield env_id
    gym.registry.pop(env_id, None)


def test_a_new_robot_and_env_class_get_their_pages(toy_robot):
    """The generator reads whatever env class an entry point names: its docstring's sections (Google "Args:" for
    the meanings), its signature and its spaces; a new robot gets a page listing its ids."""
    page = envpages.env_page(toy_robot)
    assert "`Box(-2.0, 2.0, (5,), float32)`" in page          # the id's n_joints=5, not the default 4
    assert "| 4 | -2 | 2 |" in page and "| 9 | -inf | inf |" in page
    assert "| `n_joints` | `int` | `5` *set by the id* (signature: `4`) | how many joints the arm has. |" in page
    assert "| `gain` | `float` | `1.5` | two numbers, described together over two lines. |" in page
    assert "| `scale` |  | `(1, 2)` | two numbers, described together over two lines. |" in page
    assert "| `**extra` |" in page
    assert "## Custom Notes" in page and "Always zero." in page
    assert "| `tip` | array (3,) float64 | no | yes |" in page
    assert f"[{toy_robot}](../envs/{toy_robot}.md)" in pages.robot_page("docs-toy")
    assert set(pages.env_pages()) == {envpages.page_name(i) for i in registry.env_ids()}
    assert f"{toy_robot}.md" in pages.env_pages()


def test_meanings_from_prose_and_google_sections():
    prose = ("``dt`` (control period in [1e-4, 1] s, 0.01 s), ``flag``, ``speed``\n"
             "(in (0, 1000] rad/s, 50), ``mode`` (\"a\" or \"b\")")
    assert envpages._prose_args(prose) == {"dt": "control period in [1e-4, 1] s, 0.01 s",
                                           "speed": "in (0, 1000] rad/s, 50", "mode": '"a" or "b"'}
    doc = "Summary.\n\nArgs:\n    a: first\n        continued.\n    b, c (int): both\n    **kw: rest\n\nReturns:\n    x"
    assert envpages.google_section(doc) == {"a": "first continued.", "b": "both", "c": "both", "kw": "rest"}


def test_docstring_rewrite_for_rest():
    """``|x|`` is text (outside literals), Markdown headings and tables become a rubric and a list-table, and
    literal blocks stay as written."""
    lines = ["## Rewards", "r = -|e|^2 and ``|kept|``", "", "| a | b |", "|---|---|", "| 1 | 2 |", "",
             "Example::", "", "    x = |y|", "", "paths agents/*.yml"]
    out = docstrings.rewrite(lines)
    assert out[0] == ".. rubric:: Rewards"
    assert r"r = -\|e\|^2 and ``|kept|``" in out
    assert ".. list-table::" in out and "   * - a" in out and "     - 2" in out
    assert "    x = |y|" in out
    assert r"paths agents/\*.yml" in out


def test_compare_command_must_match_its_results():
    """The results page's command is checked against the settings results.json records."""
    settings = json.loads((DOCS / "results" / "compare" / "results.json").read_text())["settings"]
    assert pages.compare_command_errors("uwmanip compare --out docs/results/compare", settings) == []
    wrong = pages.compare_command_errors("uwmanip compare --disturbance rough --seeds 10 --tasks track", settings)
    assert len(wrong) == 3
    assert pages.compare_command_errors("uwmanip train --algo ppo", settings)


def test_committed_compare_figures_are_the_ones_its_results_json_lists():
    """docs/results/compare/ is one run: each figure's SHA-256 is the one its results.json recorded."""
    hashes = pages.figure_hashes(DOCS / "results" / "compare")
    assert hashes and all(recorded == actual for recorded, actual in hashes.values()), hashes


def test_cli_help_is_the_parser(monkeypatch):
    from uwmanip.cli import build_parser

    helps = pages.cli_help(width=100)
    assert set(helps) == {"uwmanip", "uwmanip compare", "uwmanip train", "uwmanip sweep"}
    assert helps["uwmanip"].startswith("usage: uwmanip")
    monkeypatch.setenv("COLUMNS", "100")
    assert helps["uwmanip"] == build_parser().format_help()


# ---- release files --------------------------------------------------------------------------------------------
def test_license_is_the_declared_mit():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Permission is hereby granted, free of charge" in text
    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["license"] == {"text": "MIT"}


def test_citation_names_the_paper_and_the_version():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    assert str(cff["version"]) == uwmanip_gym.__version__
    paper = (cff.get("preferred-citation") or cff["references"][0])
    assert paper["title"] == "Disturbance Observer based Terminal Sliding Mode Control of an Underwater Manipulator"
    assert [a["family-names"] for a in paper["authors"]] == ["Venkatesan", "Mohan", "Kim"]
    assert paper["year"] == 2014 and "ICARCV" in paper["collection-title"]
    assert "@inproceedings{" in pages.bibtex("", "citing.md")


def test_changelog_keeps_a_changelog_and_every_env_id():
    text = (ROOT / "CHANGELOG.md").read_text()
    releases = re.findall(r"^## \[([^\]]+)\](?: - (\d{4}-\d{2}-\d{2}))?$", text, re.M)
    assert releases[0] == ("Unreleased", "")
    assert any(v == uwmanip_gym.__version__ for v, _ in releases)
    for kind in re.findall(r"^### (.+)$", text, re.M):
        assert kind in ("Added", "Changed", "Deprecated", "Removed", "Fixed", "Security")
    for env_id in registry.env_ids():
        assert f"| `{env_id}` |" in text
    assert "agents.compare" in text and "design=" in text          # the deprecations of issue 20


# ---- the built site -------------------------------------------------------------------------------------------
def _build(out: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "sphinx", *SPHINX_ARGS, str(DOCS), str(out)], cwd=ROOT,
                            capture_output=True, text=True, timeout=900)
    if result.returncode != 0:
        raise AssertionError(f"the docs build failed (warnings are errors):\n{result.stdout}\n{result.stderr}")


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The built site: $UWMANIP_DOCS_HTML, or one build per session shared by the xdist workers."""
    pytest.importorskip("sphinx", reason="the docs extra is not installed")
    given = os.environ.get("UWMANIP_DOCS_HTML")
    if given:
        path = Path(given)
        if not (path / "index.html").is_file():
            pytest.fail(f"UWMANIP_DOCS_HTML={given} has no index.html")
        return path
    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent                  # the workers' common folder
    out = shared / "docs-site"
    with open(shared / "docs-site.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)        # the first worker builds, the others wait and reuse
        if not (out / "index.html").is_file():
            if out.exists():
                shutil.rmtree(out)
            _build(out)
    return out


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("href"):
            self.links.append(attrs["href"])
        if tag in ("img", "script") and attrs.get("src"):
            self.links.append(attrs["src"])
        if tag == "link" and attrs.get("href"):
            self.links.append(attrs["href"])


@functools.lru_cache(maxsize=None)
def _parsed(path: Path) -> _Links:
    parser = _Links()
    parser.feed(path.read_text(errors="replace"))
    return parser


@pytest.mark.slow
def test_site_has_a_page_per_env_id(site):
    built = {p.stem for p in (site / "envs").glob("*.html")} - {"index"}
    assert built == set(registry.env_ids())
    for env_id in registry.env_ids():
        text = (site / "envs" / f"{env_id}.html").read_text()
        assert "<table" in text and "env-clip" in text and f"{env_id}.gif" in text
        for row in envpages.arguments(env_id):
            assert f"<code class=\"docutils literal notranslate\"><span class=\"pre\">{row.name}</span></code>" \
                in text


@pytest.mark.slow
def test_site_links_and_anchors_resolve(site):
    """Every link, image, script and stylesheet of every page points to a file of the site, and every #anchor
    to an id on its page (external links are not followed)."""
    broken = []
    for page in sorted(site.rglob("*.html")):
        for link in _parsed(page).links:
            parts = urlsplit(link)
            if parts.scheme or link.startswith("//") or link.startswith("mailto:"):
                continue
            target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{page.relative_to(site)}: {link} (no file)")
            elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in _parsed(target).ids:
                broken.append(f"{page.relative_to(site)}: {link} (no anchor)")
    assert not broken, "\n".join(broken[:50])


@pytest.mark.slow
def test_site_loads_nothing_from_the_network(site):
    """No page loads a script, stylesheet or image from another host (CI and users offline see the same site)."""
    remote = []
    for page in site.rglob("*.html"):
        for match in re.finditer(r'<(?:script|img|link)[^>]+(?:src|href)="((?:https?:)?//[^"]+)"', page.read_text()):
            remote.append(f"{page.relative_to(site)}: {match.group(1)}")
    assert not remote, remote[:20]


# ---- the site in a browser ------------------------------------------------------------------------------------
def _chromium() -> str | None:
    for name in (os.environ.get("UWMANIP_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def served(site):
    """The site over HTTP on 127.0.0.1 (an ephemeral port), for as long as the module's tests run."""
    handler = functools.partial(_QuietHandler, directory=str(site))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.mark.slow
def test_site_in_a_browser(served):
    """In chromium: the search finds an env id, each env page shows its tables and its clip, the math renders,
    and no page logs a console error or raises."""
    playwright_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (the docs extra)")
    binary = _chromium()
    if binary is None:
        pytest.skip("no chromium installed (Debian: apt-get install chromium; or set UWMANIP_CHROMIUM)")
    problems: list[str] = []
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=binary, args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page()
            page.on("console", lambda m: problems.append(f"{page.url}: console {m.type}: {m.text}")
                    if m.type == "error" else None)
            page.on("pageerror", lambda e: problems.append(f"{page.url}: page error: {e}"))
            # a fetch cut off by the next navigation (net::ERR_ABORTED: the search fetches its hits' pages for
            # their summaries) is no fault of the site; any other failed request is
            page.on("requestfailed", lambda r: None if r.failure == "net::ERR_ABORTED" else
                    problems.append(f"{page.url}: request failed: {r.url} ({r.failure})"))
            page.route(re.compile(r"^(?!http://127\.0\.0\.1:)"), lambda route: (
                problems.append(f"{page.url}: request to another host: {route.request.url}"), route.abort()))

            env_id = registry.env_ids()[-1]
            page.goto(f"{served}/search.html?q={env_id}")
            page.wait_for_selector("#search-results ul.search li", timeout=30_000)
            hits = page.eval_on_selector_all("#search-results ul.search li a", "els => els.map(e => e.href)")
            assert any(h.split("#")[0].endswith(f"envs/{env_id}.html") for h in hits), hits
            page.wait_for_load_state("networkidle")

            for env_id in registry.env_ids():
                page.goto(f"{served}/envs/{env_id}.html")
                page.wait_for_load_state("load")
                assert page.locator("h1").first.inner_text().strip().startswith(env_id)
                headers = page.eval_on_selector_all("table th", "els => els.map(e => e.innerText.trim())")
                assert "argument" in headers and "index" in headers and "key" in headers, headers
                clip = page.locator("figure.env-clip img")
                assert clip.count() == 1
                width = clip.evaluate("img => img.complete ? img.naturalWidth : -1")
                assert width > 0, f"{env_id}: the clip did not load"

            page.goto(f"{served}/model.html")
            page.wait_for_function("document.querySelectorAll('mjx-container').length > 10", timeout=30_000)
            for path in ("index.html", "envs/index.html", "results/index.html", "cli.html", "api/uwmanip_gym.html"):
                page.goto(f"{served}/{path}")
                page.wait_for_load_state("load")
        finally:
            browser.close()
    assert not problems, "\n".join(problems)


def test_digest_helper_matches_hashlib(tmp_path):
    """figure_hashes reads the files it compares (a missing file is None, never a match)."""
    (tmp_path / "results.json").write_text(json.dumps({"figures": {"a.png": "0" * 64, "b.png": "1" * 64}}))
    (tmp_path / "a.png").write_bytes(b"x")
    assert pages.figure_hashes(tmp_path) == {"a.png": ("0" * 64, hashlib.sha256(b"x").hexdigest()),
                                             "b.png": ("1" * 64, None)}
