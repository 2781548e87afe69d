"""The site's other generated parts: pages written into docs/ at build time, and the Markdown that replaces a
marker comment (``<!-- uwdocs:NAME args -->``) in a committed page when Sphinx reads it.

The markers are HTML comments, so a page reads the same on GitHub without them; :data:`MARKERS` lists them.
Generated pages live in folders that git ignores (:data:`GENERATED`), and every build writes them anew, removing
the pages of ids that are no longer registered.

This module imports no Sphinx: the tests call its functions directly.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import importlib
import inspect
import io
import json
import os
import pkgutil
import re
import shlex
import shutil
from pathlib import Path
from typing import Callable

from uwdocs import envpages
from uwdocs.envpages import DOCS, google_section

__all__ = ["GENERATED", "MARKERS", "ROOT", "api_modules", "cli_help", "compare_command_errors", "expand_markers",
           "write_generated"]

ROOT = DOCS.parent
PACKAGES = ("uwmanip_gym", "baselines", "agents", "uwmanip")          # the layers, top last (docs/contributing.md)
GENERATED = ("envs", "robots", "api", "notebooks")                    # folders of docs/ the build writes
KEEP = {"envs": {"index.md"}, "robots": {"index.md"}}                 # committed pages inside them
_MARKER = re.compile(r"^<!--\s*uwdocs:([\w-]+)(.*?)-->\s*$", re.M)


def _write(path: Path, text: str) -> None:
    """Write only when the text changes (Sphinx re-reads a page whose file is newer)."""
    if path.is_file() and path.read_text() == text:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _clean(folder: Path, keep: set[str]) -> None:
    """Remove the generated files of ``folder`` that are not in ``keep`` (committed pages stay)."""
    if not folder.is_dir():
        return
    for path in folder.iterdir():
        if path.name in KEEP.get(folder.name, set()) or path.name in keep:
            continue
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


# ---- generated pages ------------------------------------------------------------------------------------------
def env_pages() -> dict[str, str]:
    """docs/envs/<id>.md for every registered env id: file name -> Markdown."""
    from uwmanip_gym import registry

    return {envpages.page_name(i): envpages.env_page(i, envpages.clip_of(i)) for i in registry.env_ids()}


def _value(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def robot_page(name: str) -> str:
    """docs/robots/<name>.md: a robot of the registry, its env ids and its nominal parameters."""
    from uwmanip_gym import registry

    robot = registry.robot(name)
    out = [f"({'robot-' + name})=", f"# {robot.title[:1].upper()}{robot.title[1:]}", "",
           f"The robot `{name}` of `uwmanip_gym.registry.ROBOTS`.", "",
           "| | |", "|---|---|",
           f"| Source of its numbers | {envpages._cell(robot.source) or '-'} |",
           f"| Env entry point | `{robot.entry_point}` |",
           f"| Vector entry point | `{robot.vector_entry_point}` |", "",
           "## Its env ids", "", "| env id | task | kind |", "|---|---|---|"]
    for env_id in registry.env_ids(name):
        task = registry.task(env_id)
        out.append(f"| [{env_id}](../envs/{envpages.page_name(env_id)}) | {envpages._cell(task.title)} | "
                   f"{task.kind} |")
    params = robot.params()
    out += ["", "## Nominal parameters", "",
            f"`{type(params).__module__}.{type(params).__qualname__}()` (what a controller knows; each episode's "
            "plant is drawn around it, [Disturbances](../disturbances.md)):", ""]
    if dataclasses.is_dataclass(params):
        meanings = google_section(inspect.getdoc(type(params)) or "", ("Attributes:",))
        out += ["| field | value | meaning |", "|---|---|---|"]
        for f in dataclasses.fields(params):
            meaning = envpages.markdown_of_docstring(meanings.get(f.name, ""))
            out.append(f"| `{f.name}` | {envpages._code(_value(getattr(params, f.name)))} | "
                       f"{envpages._cell(meaning)} |")
    else:
        out += ["```", repr(params), "```"]
    out += ["", "The arm's geometry and physics: [The arm model](../model.md); any serial arm as data: "
            "[Arms](../arms.md).", ""]
    return "\n".join(out)


def robot_pages() -> dict[str, str]:
    from uwmanip_gym import registry

    return {f"{name}.md": robot_page(name) for name in registry.ROBOTS}


def api_modules() -> list[str]:
    """The public modules of the four packages (no module or package whose name starts with "_", no
    ``__main__``), packages before their modules, in the layers' order."""
    names = []
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        names.append(package)
        for info in pkgutil.walk_packages(pkg.__path__, package + "."):
            parts = info.name.split(".")
            if any(p.startswith("_") for p in parts[1:]):
                continue
            names.append(info.name)
    return names


def _packages_of(modules: list[str]) -> dict[str, list[str]]:
    """package -> its modules (a page each): the four packages and their subpackages, each with the modules
    directly in it."""
    packages = [m for m in modules if hasattr(importlib.import_module(m), "__path__")]
    out: dict[str, list[str]] = {p: [] for p in packages}
    for m in modules:
        if m in out:
            continue
        out[m.rsplit(".", 1)[0]].append(m)
    return out


def _first_line(module: str) -> str:
    doc = inspect.getdoc(importlib.import_module(module)) or ""
    line = " ".join(doc.split("\n\n")[0].split())
    return envpages._cell(line)


def _reexports(package: str) -> list[str]:
    """The names a package's ``__all__`` re-exports from its modules, as links to where they are documented."""
    pkg = importlib.import_module(package)
    rows = []
    for name in getattr(pkg, "__all__", ()):
        obj = getattr(pkg, name, None)
        home = getattr(obj, "__module__", None)
        if home and home != package and (inspect.isclass(obj) or inspect.isfunction(obj)):
            rows.append(f"| `{name}` | {{py:obj}}`{home}.{obj.__qualname__}` |")
        elif inspect.ismodule(obj):
            rows.append(f"| `{name}` | {{py:mod}}`{obj.__name__}` |")
    return rows


def api_pages() -> dict[str, str]:
    """docs/api/index.md and a page per package (and subpackage) with an ``automodule`` per module.

    A package's own page shows its docstring and the table of what it re-exports; each name is documented once,
    in the module that defines it (so cross-references have one target)."""
    modules = api_modules()
    groups = _packages_of(modules)
    pages = {}
    index = ["# API reference", "",
             "Generated from the docstrings (Google style: `Args:`, `Attributes:`, `Returns:`) of every public "
             "module, one page per package, the layers from the env up ([Contributing](../contributing.md)).", "",
             "| module | what it is |", "|---|---|"]
    for package, members in groups.items():
        for m in [package] + members:
            index.append(f"| [`{m}`]({package}.md) | {_first_line(m)} |")
    index += ["", "```{toctree}", ":hidden:", "", *groups, "```", ""]
    pages["index.md"] = "\n".join(index)
    for package, members in groups.items():
        pkg = importlib.import_module(package)
        own = [n for n, obj in vars(pkg).items() if not n.startswith("_") and getattr(obj, "__module__", None) ==
               package and (inspect.isclass(obj) or inspect.isfunction(obj))]
        body = [f"# `{package}`", "", "```{eval-rst}", f".. automodule:: {package}",
                *([f"   :members: {', '.join(own)}"] if own else []), "```", ""]
        rows = _reexports(package)
        if rows:
            body += ["What it exports, documented where it is defined:", "", "| name | defined in |", "|---|---|",
                     *rows, ""]
        subs = [m for m in groups if m != package and m.rsplit(".", 1)[0] == package]
        if subs:
            body += ["Subpackages: " + ", ".join(f"[`{m}`]({m}.md)" for m in subs) + ".", ""]
        for m in members:
            body += [f"## `{m}`", "", "```{eval-rst}", f".. automodule:: {m}", "   :members:",
                     "   :show-inheritance:", "```", ""]
        pages[f"{package}.md"] = "\n".join(body)
    return pages


def notebook_files() -> dict[str, Path]:
    """notebooks/*.ipynb, copied into docs/notebooks/ (they render from their committed outputs)."""
    return {p.name: p for p in sorted((ROOT / "notebooks").glob("*.ipynb"))}


def notebook_copy(source: Path) -> str:
    """A notebook as docs/notebooks/ holds it: its markdown cells' links to ``../docs/X`` (right from notebooks/)
    point to ``../X`` (right from docs/notebooks/); outputs and code are left as committed."""
    nb = json.loads(source.read_text())
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "markdown":
            continue
        text = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
        cell["source"] = re.sub(r"\]\(\.\./docs/", "](../", text)
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


def notebook_index(names: list[str]) -> str:
    """docs/notebooks/index.md: the notebooks, rendered from the outputs committed with them."""
    return "\n".join([
        "# Notebooks", "",
        "The notebooks of notebooks/, shown with the outputs committed in them: the site runs none of them. "
        "`python notebooks/build.py --execute` rebuilds and runs them (`UWMANIP_QUICK=1` for the quick mode "
        "the test suite runs, well under three minutes each).", "",
        "```{toctree}", ":maxdepth: 1", "", *[n.rsplit(".", 1)[0] for n in names], "```", ""])


def write_generated() -> list[Path]:
    """Write every generated page (and remove stale ones); returns the files written or kept."""
    written = []
    plan: dict[str, dict[str, str]] = {"envs": env_pages(), "robots": robot_pages(), "api": api_pages()}
    for folder, pages in plan.items():
        _clean(DOCS / folder, set(pages))
        for name, text in pages.items():
            _write(DOCS / folder / name, text)
            written.append(DOCS / folder / name)
    notebooks = notebook_files()
    _clean(DOCS / "notebooks", set(notebooks) | {"index.md"})
    _write(DOCS / "notebooks" / "index.md", notebook_index(list(notebooks)))
    written.append(DOCS / "notebooks" / "index.md")
    for name, source in notebooks.items():
        target = DOCS / "notebooks" / name
        _write(target, notebook_copy(source))
        written.append(target)
    return written


# ---- markers: generated parts of committed pages --------------------------------------------------------------
def _up(page: str) -> str:
    """The relative path from page ``page`` (relative to docs/) back to docs/."""
    return "../" * page.count("/")


def env_table(args: str, page: str) -> str:
    """Every registered env id with its robot and task (docs/envs/index.md, the front page)."""
    from uwmanip_gym import registry

    up = _up(page)
    out = ["| env id | robot | task | episode |", "|---|---|---|---|"]
    for entry in registry.TASKS:
        robot = registry.robot(entry.robot)
        out.append(f"| [{entry.env_id}]({up}envs/{envpages.page_name(entry.env_id)}) | "
                   f"[{robot.name}]({up}robots/{robot.name}.md) | {envpages._cell(entry.title)} | "
                   f"{entry.duration:g} s |")
    return "\n".join(out)


def robot_table(args: str, page: str) -> str:
    from uwmanip_gym import registry

    up = _up(page)
    out = ["| robot | what | env ids |", "|---|---|---|"]
    for name, robot in registry.ROBOTS.items():
        ids = ", ".join(f"[{i}]({up}envs/{envpages.page_name(i)})" for i in registry.env_ids(name)) or "none yet"
        out.append(f"| [{name}]({up}robots/{name}.md) | {envpages._cell(robot.title)} | {ids} |")
    return "\n".join(out)


def profile_table(args: str, page: str) -> str:
    """Every field of DisturbanceConfig in every profile of PROFILES, with its meaning (docs/disturbances.md)."""
    from uwmanip_gym.disturbances import PROFILES, DisturbanceConfig

    meanings = google_section(inspect.getdoc(DisturbanceConfig) or "", ("Attributes:",))
    names = list(PROFILES)
    out = ["| field | " + " | ".join(f"`{n}`" for n in names) + " | meaning |",
           "|---|" + "---|" * len(names) + "---|"]
    for f in dataclasses.fields(DisturbanceConfig):
        values = [envpages._code(_value(getattr(PROFILES[n], f.name))) for n in names]
        out.append(f"| `{f.name}` | " + " | ".join(values) + f" | {envpages._cell(meanings.get(f.name, ''))} |")
    return "\n".join(out)


def controller_table(args: str, page: str) -> str:
    """Every controller of ``baselines.ALL_CONTROLLERS`` with its class and its docstring's first line."""
    import baselines

    out = ["| name | class | what it is | in the default comparison |", "|---|---|---|---|"]
    try:
        from uwmanip.compare import DEFAULT_CONTROLLERS
    except ImportError:                                   # pragma: no cover (the comparison's home moved)
        DEFAULT_CONTROLLERS = ()
    for name, cls in baselines.ALL_CONTROLLERS.items():
        doc = " ".join((inspect.getdoc(cls) or "").split("\n\n")[0].split())
        out.append(f"| `{name}` | {{py:class}}`{cls.__module__}.{cls.__qualname__}` | {envpages._cell(doc)} | "
                   f"{'yes' if name in DEFAULT_CONTROLLERS else 'no'} |")
    return "\n".join(out)


def agent_table(args: str, page: str) -> str:
    """The shipped agents (``agents.PRETRAINED``) with their folders and what their policy.json records."""
    from agents.pretrained import PRETRAINED_DIR, SHIPPED, agent_folder, display_name

    out = ["| agent | `(env_id, name)` | folder | algorithm | input pipeline | how it was made |",
           "|---|---|---|---|---|---|"]
    for env_id, name in SHIPPED:
        folder = agent_folder(env_id, name)
        meta = json.loads((PRETRAINED_DIR / folder / "policy.json").read_text())
        stages = ", ".join(str(s.get("stage", "?")) if isinstance(s, dict) else str(s)
                           for s in meta.get("pipeline", [])) or "-"
        out.append(f"| {display_name(name)} | `(\"{env_id}\", \"{name}\")` | `agents/pretrained/{folder}/` | "
                   f"{envpages._cell(str(meta.get('algo', '?')).upper())} | {envpages._cell(stages)} | "
                   f"{envpages._code(meta['command']) if meta.get('command') else '-'} |")
    return "\n".join(out)


def sweep_table(args: str, page: str) -> str:
    """The committed sweep specs (sweeps/*.yml) with the first sentence of their leading comment."""
    out = ["| spec | what it runs |", "|---|---|"]
    for path in sorted((ROOT / "sweeps").glob("*.yml")):
        words = []
        for line in path.read_text().splitlines():
            if not line.startswith("#") or line[1:].startswith("   "):     # the comment ends, or a command
                break
            words.append(line[1:].strip())
        text = " ".join(words)
        first = re.split(r"(?<=\.)\s", text, maxsplit=1)[0] if text else ""
        out.append(f"| `sweeps/{path.name}` | {envpages._cell(first)} |")
    return "\n".join(out)


def _parser() -> argparse.ArgumentParser:
    from uwmanip.cli import build_parser

    return build_parser()


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:                       # argparse keeps its subparsers as an action
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def cli_help(width: int = 80) -> dict[str, str]:
    """``uwmanip --help`` and each ``uwmanip COMMAND --help`` as the command prints them, ``width`` columns."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)                   # argparse wraps at the terminal's width
    try:
        parser = _parser()
        out = {"uwmanip": parser.format_help()}
        for name, sub in _subcommands(parser).items():
            out[f"uwmanip {name}"] = sub.format_help()
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return out


def cli_sections(args: str, page: str) -> str:
    out = []
    for command, text in cli_help().items():
        out += [f"## `{command}`", "", f"`{command} --help`:", "", "```text", text.rstrip(), "```", ""]
    return "\n".join(out)


# ---- the comparison's results ---------------------------------------------------------------------------------
def _fmt(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits; "–" for null or NaN (a metric that does not apply to the task)."""
    if x is None or x != x:
        return "–"
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:.{digits}g}"
    return f"{x:.{digits - 1}e}"


def compare_command_errors(command: str, settings: dict) -> list[str]:
    """How ``command`` (a ``uwmanip compare ...`` line) disagrees with the settings a results.json records."""
    words = shlex.split(command)
    if words[:2] != ["uwmanip", "compare"]:
        return [f"{command!r} is not a `uwmanip compare` command"]
    parser = _subcommands(_parser())["compare"]
    with contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            args = parser.parse_args(words[2:])
        except SystemExit:
            return [f"{command!r} does not parse: {err.getvalue().strip()}"]
    from uwmanip_gym import registry

    problems = []
    if args.disturbance != settings.get("disturbance"):
        problems.append(f"--disturbance {args.disturbance} but the results are of {settings.get('disturbance')!r}")
    seeds = list(range(args.seed_start, args.seed_start + args.seeds))
    if seeds != list(settings.get("seeds", [])):
        problems.append(f"seeds {seeds[0]}..{seeds[-1]} but the results have {len(settings.get('seeds', []))} "
                        "other seeds")
    tasks = [registry.by_name(t).env_id for t in args.tasks]
    if tasks != list(settings.get("tasks", [])):
        problems.append(f"tasks {tasks} but the results have {settings.get('tasks')}")
    return problems


def compare_results(args: str, page: str) -> str:
    """Tables and figures of one committed ``uwmanip compare`` run, read from its results.json.

    Marker arguments: the folder (relative to the page) and ``command="uwmanip compare ..."``, the command that
    wrote it, which is checked against the settings in results.json and printed under each table and figure.
    """
    from uwmanip_gym import registry

    words = shlex.split(args)
    folder_arg = words[0]
    options = dict(w.split("=", 1) for w in words[1:])
    command = options["command"]
    folder = (DOCS / page).parent / folder_arg
    results = json.loads((folder / "results.json").read_text())
    settings = results["settings"]
    problems = compare_command_errors(command, settings)
    if problems:
        raise ValueError(f"{folder / 'results.json'}: {'; '.join(problems)}")
    metrics = results["metrics"]
    shown = ("joint_rmse", "task_rmse", "settling_time", "overshoot", "steady_state_error", "torque_fluctuation")
    made = f"Made by `{command}` ({len(settings['seeds'])} seeds, disturbance `{settings['disturbance']}`; " \
           f"[results.json]({folder_arg}/results.json))."
    out = [f"Disturbance profile `{settings['disturbance']}`, seeds {settings['seeds'][0]}–{settings['seeds'][-1]} "
           f"({len(settings['seeds'])} episodes per policy and task), policies "
           f"{', '.join(f'`{p}`' for p in settings['policies'])}; the run took {settings['wall_time_s']:.1f} s.", ""]
    for env_id in settings["tasks"]:
        entry = registry.task(env_id)
        rows = [r for r in results["summary"] if r["env_id"] == env_id]
        out += [f"### [{env_id}](../envs/{envpages.page_name(env_id)})", "",
                f"Mean ± 95% confidence interval over the seeds. {made}", "",
                "| policy | " + " | ".join(f"{m} [{metrics[m]['unit']}]" for m in shown) + " |",
                "|---|" + "---|" * len(shown)]
        for r in rows:
            cells = [f"{_fmt(r[m])} ± {_fmt(r.get(m + '_ci95'), 2)}" if _fmt(r.get(m)) != "–" else "–"
                     for m in shown]
            out.append(f"| {r['policy']} | " + " | ".join(cells) + " |")
        out.append("")
        for fig in entry.figures:
            if fig.file not in results.get("figures", {}):
                continue
            out += [f"```{{figure}} {folder_arg}/{fig.file}", f":alt: {fig.file}", "",
                    f"`{fig.function}`{' (the first seed)' if fig.seeded else ''}. {made}", "```", ""]
    claims = results.get("claims", [])
    if claims:
        out += ["### The claims checked", "", f"Paired differences over the seeds. {made}", "",
                "| claim | verdict | evidence |", "|---|---|---|"]
        out += [f"| {envpages._cell(c['claim'])} | {c['verdict']} | {envpages._cell(c['evidence'])} |" for c in claims]
        out.append("")
    out += ["### The metrics", "", "| metric | unit | meaning |", "|---|---|---|"]
    out += [f"| `{m}` | {v['unit']} | {envpages._cell(v['description'])} |" for m, v in metrics.items()]
    return "\n".join(out)


def figure_hashes(folder: Path) -> dict[str, tuple[str, str | None]]:
    """Each figure a results.json lists: (the SHA-256 it records, the committed file's SHA-256 or None)."""
    results = json.loads((folder / "results.json").read_text())
    out = {}
    for name, digest in results.get("figures", {}).items():
        path = folder / name
        out[name] = (digest, hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None)
    return out


def bibtex(args: str, page: str) -> str:
    """BibTeX of the software and of its reference, from CITATION.cff (docs/citing.md)."""
    import yaml

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())

    def names(people):                      # a name that is not a person's stays one word: {the ... contributors}
        return " and ".join(f"{p['family-names']}, {p['given-names']}" if "family-names" in p else f"{{{p['name']}}}"
                            for p in people)

    ref = cff.get("preferred-citation") or cff["references"][0]
    soft = ["@software{uwmanip_gym,", f"  title = {{{cff['title']}}},", f"  author = {{{names(cff['authors'])}}},",
            f"  version = {{{cff['version']}}},", f"  year = {{{str(cff.get('date-released', ''))[:4]}}},",
            f"  license = {{{cff['license']}}},", "}"]
    paper = ["@inproceedings{venkatesan2014tsmcdob,", f"  title = {{{ref['title']}}},",
             f"  author = {{{names(ref['authors'])}}},", f"  booktitle = {{{ref['collection-title']}}},",
             f"  year = {{{ref['year']}}},"]
    if "start" in ref and "end" in ref:          # CITATION.cff may know only the first page: no pages then
        paper.append(f"  pages = {{{ref['start']}--{ref['end']}}},")
    if "publisher" in ref:
        paper.append(f"  publisher = {{{ref['publisher']['name']}}},")
    if "isbn" in ref:
        paper.append(f"  isbn = {{{ref['isbn']}}},")
    if "doi" in ref:
        paper.append(f"  doi = {{{ref['doi']}}},")
    paper.append("}")
    return "\n".join(["```bibtex", *(line.replace("&", r"\&") for line in paper + [""] + soft), "```"])


MARKERS: dict[str, Callable[[str, str], str]] = {
    "env-table": env_table, "robot-table": robot_table, "profiles": profile_table, "controllers": controller_table,
    "agents": agent_table, "sweeps": sweep_table, "cli": cli_sections, "compare-results": compare_results,
    "bibtex": bibtex,
}


def expand_markers(text: str, page: str) -> tuple[str, list[str]]:
    """``text`` of page ``page`` (relative to docs/) with each marker replaced by its Markdown, and the problems
    found (unknown markers)."""
    problems = []

    def replace(match: re.Match) -> str:
        name, args = match.group(1), match.group(2).strip()
        if name not in MARKERS:
            problems.append(f"unknown marker uwdocs:{name} (known: {', '.join(MARKERS)})")
            return match.group(0)
        return MARKERS[name](args, page)

    return _MARKER.sub(replace, text), problems
