"""One page per registered env id, written from the code at build time.

Everything on a page is read from the code, so nothing can drift from it:

* the registry (:mod:`uwmanip_gym.registry`): the id's robot, task, kind and title, the task's length;
* Gymnasium's registration (``gymnasium.spec(env_id)``): the entry points and the id's keyword arguments;
* the env class that the entry point names: its docstring, split at its ``## Section`` headings (Gymnasium's
  layout: Description, Action Space, Observation Space, Rewards, Starting State, Episode End, Arguments, Info,
  Version History) and :func:`inspect.signature` of its constructor (the arguments' types and defaults);
* one ``gym.make(env_id)`` with a reset and a step: the spaces, the observation's fields, the ``info`` keys.

Nothing here assumes the paper's arm or its env class: a TaskEntry of another robot with another env class gets
its page from that class's docstring and that env's spaces. Attributes the paper's env has and another may not
(``obs_layout``, ``torque_limits``, ``dt``) are used when present.

This module imports no Sphinx: the tests call :func:`env_page` and :func:`arguments` directly.
"""

from __future__ import annotations

import inspect
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Argument", "CLIP_FOLDER", "CLIP_MANIFEST", "Clip", "SECTION_ORDER", "arguments", "clip_of",
           "docstring_sections", "entry_class", "google_section", "env_page", "info_rows", "markdown_of_docstring"]

DOCS = Path(__file__).resolve().parents[2]               # docs/
CLIP_FOLDER = DOCS / "figures" / "envs"                  # written by scripts/env_clips.py
CLIP_MANIFEST = CLIP_FOLDER / "clips.json"
CLIP_COMMAND = "python scripts/env_clips.py --env {env_id}"

# Gymnasium's order of an env page's sections; a docstring's other sections follow in their own order
SECTION_ORDER = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
                 "Arguments", "Info", "Version History")
_HEADING = re.compile(r"^##\s+(.+?)\s*#*\s*$")
_ROLE = re.compile(r":(?:py:)?(class|func|meth|data|attr|mod|obj|exc|const):`([^`]+)`")
_DOCS_FILE = re.compile(r"(?<!\]\()(?<![\w/.\[])docs/([\w-]+)\.md\b")   # not inside a link's target
_MAX_ROWS = 64                                           # element rows of a space table; larger spaces: summary only


@dataclass(frozen=True)
class Argument:
    """One constructor argument of an env class, as its page lists it.

    Attributes:
        name: the parameter's name (``**name`` for a catch-all of keywords).
        annotation: its type as written in the signature ("" when it has none).
        default: the signature's default as Python writes it (``repr``), or "required".
        value: what ``gym.make(env_id)`` passes for it when the id sets it (``repr``), else None.
        meaning: what the docstring says of it ("" when it says nothing).
    """

    name: str
    annotation: str
    default: str
    value: str | None
    meaning: str


@dataclass(frozen=True)
class Clip:
    """A committed clip of an env id (docs/figures/envs/, written by scripts/env_clips.py)."""

    file: Path
    policy: str
    seed: int
    frames: int
    command: str


def entry_class(env_id: str) -> type:
    """The class (or factory) that ``gym.make(env_id)`` calls, from the id's registered entry point."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    entry = gym.spec(env_id).entry_point
    return load_env_creator(entry) if isinstance(entry, str) else entry


def _entry_name(entry) -> str:
    if entry is None:
        return ""
    if isinstance(entry, str):
        return entry
    return f"{entry.__module__}:{entry.__qualname__}"


def docstring_sections(obj) -> dict[str, str]:
    """The docstring of ``obj`` split at its ``## Heading`` lines, heading -> text, in the docstring's order.

    Text before the first heading goes under "Description" (so a docstring without headings is all
    description). A heading that appears twice keeps both texts, joined.
    """
    doc = inspect.getdoc(obj) or ""
    sections: dict[str, list[str]] = {}
    current = "Description"
    for line in doc.splitlines():
        match = _HEADING.match(line)
        if match:
            current = match.group(1).strip()
            sections.setdefault(current, [])
            continue
        sections.setdefault(current, []).append(line)
    out = {}
    for name, lines in sections.items():
        text = "\n".join(lines).strip("\n")
        if text.strip():
            out[name] = text
    return out


def markdown_of_docstring(text: str, depth: int = 1) -> str:
    """A docstring's text as MyST Markdown on a page ``depth`` folders below docs/.

    reST roles (``:class:`x```) become MyST roles (``{py:class}`x```), and a mention of a Markdown page of
    docs/ (``docs/model.md``) becomes a link to it, so the build checks that it exists.
    """
    up = "../" * depth
    text = _ROLE.sub(lambda m: f"{{py:{m.group(1)}}}`{m.group(2)}`", text)
    lines = []
    fence = False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        if not fence:
            # not inside inline code: split on backticks, rewrite the even (outside) parts only
            parts = line.split("`")
            for i in range(0, len(parts), 2):
                parts[i] = _DOCS_FILE.sub(lambda m: f"[docs/{m.group(1)}.md]({up}{m.group(1)}.md)"
                                          if (DOCS / f"{m.group(1)}.md").is_file() else m.group(0), parts[i])
            line = "`".join(parts)
        lines.append(line)
    return "\n".join(lines)


# ---- the arguments --------------------------------------------------------------------------------------------
def google_section(doc: str, headings: tuple[str, ...] = ("Args:", "Arguments:", "Parameters:")) -> dict[str, str]:
    """Google style: the first section of ``doc`` under one of ``headings`` ("Args:", or "Attributes:"), as
    name -> text. An item may name several (``a, b: text``) and run on over more indented lines."""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        if line.strip() not in headings:
            continue
        base = len(line) - len(line.lstrip())
        names, buf, item_indent = None, [], None

        def flush() -> None:
            if names is not None:
                for n in names:
                    out[n] = " ".join(buf).strip()

        for item in lines[i + 1:]:
            if not item.strip():
                continue
            indent = len(item) - len(item.lstrip())
            if indent <= base:
                break
            if item_indent is None:
                item_indent = indent
            head = re.match(r"^\s*(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)(?:\s*\([^)]*\))?:(?:\s+(.*))?$", item)
            if indent == item_indent and head:
                flush()
                names = [n.strip().lstrip("*") for n in head.group(1).split(",")]
                buf = [head.group(2) or ""]
            elif names is not None:
                buf.append(item.strip())
        flush()
        break
    return out


def _balanced(text: str, start: int) -> str | None:
    """The text inside the bracket opening at ``text[start]``, or None if it does not close. Any closing bracket
    closes any opening one, so an interval written "(0, 1000]" inside the parentheses counts as one pair."""
    depth = 0
    for i in range(start, len(text)):
        if text[i] in "([":
            depth += 1
        elif text[i] in ")]":
            depth -= 1
            if depth == 0:
                return text[start + 1:i]
    return None


def _prose_args(section: str) -> dict[str, str]:
    """Gymnasium style: an ``## Arguments`` section of prose naming each argument as ````name```` followed by
    its meaning in parentheses; name -> meaning (an argument named without parentheses is left out)."""
    out: dict[str, str] = {}
    flat = " ".join(section.split())
    for match in re.finditer(r"``(\w+)``\s*\(", flat):
        inner = _balanced(flat, match.end() - 1)
        if inner is not None and match.group(1) not in out:
            out[match.group(1)] = inner.strip()
    return out


def _annotation(param: inspect.Parameter) -> str:
    ann = param.annotation
    if ann is inspect.Parameter.empty:
        return ""
    if isinstance(ann, str):
        return ann
    return inspect.formatannotation(ann)


def arguments(env_id: str) -> list[Argument]:
    """The constructor arguments of ``env_id``'s env class, in the signature's order, with the values the id
    sets (Gymnasium's registered kwargs) and the meanings its docstrings give."""
    import gymnasium as gym

    cls = entry_class(env_id)
    sig = inspect.signature(cls)
    init = getattr(cls, "__init__", None) if inspect.isclass(cls) else None
    meanings: dict[str, str] = {}
    meanings.update(_prose_args(docstring_sections(cls).get("Arguments", "")))
    meanings.update(google_section(inspect.getdoc(cls) or ""))
    if init is not None:
        meanings.update(google_section(inspect.getdoc(init) or ""))
    set_by_id = dict(gym.spec(env_id).kwargs)
    rows = []
    for param in sig.parameters.values():
        if param.kind is inspect.Parameter.VAR_POSITIONAL:
            name = "*" + param.name
        elif param.kind is inspect.Parameter.VAR_KEYWORD:
            name = "**" + param.name
        else:
            name = param.name
        default = "required" if param.default is inspect.Parameter.empty else repr(param.default)
        if param.kind in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD):
            default = ""
        value = repr(set_by_id[param.name]) if param.name in set_by_id else None
        rows.append(Argument(name, _annotation(param), default, value, meanings.get(param.name, "")))
    return rows


# ---- the spaces and the info dict -----------------------------------------------------------------------------
def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _code(text: str) -> str:
    text = str(text)
    fence = "``" if "`" in text else "`"
    pad = " " if "`" in text else ""
    return _cell(f"{fence}{pad}{text}{pad}{fence}")


def _number(x: float) -> str:
    x = float(x)
    if np.isinf(x):
        return "-inf" if x < 0 else "inf"
    return f"{x:g}"


def _box_rows(space, names: list[str] | None, extra: list[str] | None) -> list[str]:
    low = np.asarray(space.low).ravel()
    high = np.asarray(space.high).ravel()
    rows = []
    for i in range(low.size):
        cells = [str(i)]
        if names is not None:
            cells.append(names[i])
        cells += [_number(low[i]), _number(high[i])]
        if extra is not None:
            cells.append(extra[i])
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def _observation_names(env, size: int) -> list[str] | None:
    """Element names of the flat observation from the env's ``obs_layout`` (``q[0]``, ...), if it has one."""
    layout = getattr(env.unwrapped, "obs_layout", None)
    if layout is None or not hasattr(layout, "fields") or not hasattr(layout, "slice"):
        return None
    names = [""] * size
    try:
        for field in layout.fields:
            sl = layout.slice(field)
            for k, i in enumerate(range(*sl.indices(size))):
                names[i] = f"`{field}[{k}]`"
    except (AttributeError, KeyError, TypeError, ValueError):   # a layout of another shape: indices only
        return None
    return names if all(names) else None


def _describe(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, (int, np.integer)):
        return "int"
    if isinstance(value, (float, np.floating)):
        return "float"
    if isinstance(value, np.ndarray):
        return f"array {value.shape} {value.dtype}"
    if isinstance(value, dict):
        return "dict"
    return type(value).__name__


def info_rows(env_id: str) -> list[tuple[str, str, str, str]]:
    """The ``info`` keys of one reset and one step (zero action) of ``env_id``, seed 0: (key, type, in reset's
    info, in step's info), keys in sorted order."""
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        _, reset_info = env.reset(seed=0)
        action = np.zeros(env.action_space.shape, env.action_space.dtype) if hasattr(env.action_space, "shape") \
            else env.action_space.sample()
        _, _, _, _, step_info = env.step(action)
    finally:
        env.close()
    rows = []
    for key in sorted(set(reset_info) | set(step_info)):
        value = step_info.get(key, reset_info.get(key))
        rows.append((key, _describe(value), "yes" if key in reset_info else "no", "yes" if key in step_info else "no"))
    return rows


# ---- the clip -------------------------------------------------------------------------------------------------
def clip_of(env_id: str) -> Clip | None:
    """The committed clip of ``env_id`` (scripts/env_clips.py's manifest and file), or None."""
    if not CLIP_MANIFEST.is_file():
        return None
    entry = json.loads(CLIP_MANIFEST.read_text()).get(env_id)
    if entry is None:
        return None
    file = CLIP_FOLDER / entry["file"]
    if not file.is_file():
        return None
    return Clip(file, entry["policy"], int(entry["seed"]), int(entry["frames"]), CLIP_COMMAND.format(env_id=env_id))


# ---- the page -------------------------------------------------------------------------------------------------
def page_name(env_id: str) -> str:
    """The page's file name under docs/envs/."""
    return f"{env_id}.md"


def env_page(env_id: str, clip: Clip | None = None) -> str:
    """The Markdown (MyST) page of ``env_id``, for docs/envs/<env_id>.md."""
    import gymnasium as gym

    from uwmanip_gym import registry

    entry = registry.task(env_id)
    robot = registry.robot(entry.robot)
    spec = gym.spec(env_id)
    cls = entry_class(env_id)
    sections = docstring_sections(cls)
    env = gym.make(env_id)
    try:
        unwrapped = env.unwrapped
        act, obs = env.action_space, env.observation_space
        steps = env.spec.max_episode_steps if env.spec is not None else None
        dt = getattr(unwrapped, "dt", None)
        obs_names = _observation_names(env, int(np.prod(obs.shape))) if hasattr(obs, "low") else None
        limits = getattr(unwrapped, "torque_limits", None)
    finally:
        env.close()

    out: list[str] = [f"({anchor(env_id)})=", f"# {env_id}", "", f"{entry.title[:1].upper()}{entry.title[1:]}.", ""]
    summary = [("Robot", f"[{robot.title}](../robots/{robot.name}.md)"),
               ("Task", f"`{entry.name}` ({entry.kind}); random variant (`randomize=True`): {entry.random_variant}"),
               ("Action space", _code(act)),
               ("Observation space", _code(obs))]
    if steps is not None:
        length = f"{steps} steps"
        if dt is not None:
            length += f" ({entry.duration:g} s at dt = {dt:g} s)"
        summary.append(("Episode", length + ", then truncated"))
    summary += [("Make", _code(f'gymnasium.make("{env_id}")')),
                ("Entry point", _code(_entry_name(spec.entry_point))),
                ("Vector entry point", _code(_entry_name(spec.vector_entry_point)) if spec.vector_entry_point else
                 "none (use `gymnasium.make_vec(..., vectorization_mode=\"sync\")`)"),
                ("Compared by default", "yes (`uwmanip compare`)" if entry.compare else
                 f"no (`uwmanip compare --tasks {entry.name}`)")]
    out += ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in summary] + [""]

    if clip is not None:
        rel = clip.file.relative_to(DOCS).as_posix()
        out += [f"```{{figure}} ../{rel}", f":alt: {env_id} rendered with render_mode=\"rgb_array\"",
                ":figclass: env-clip", ":width: 360px", "",
                f"{clip.policy} on seed {clip.seed}, as the env renders it ({clip.frames} frames; "
                f"`{clip.command}`).", "```", ""]

    used = set()

    def section(name: str, generated: list[str] | None = None) -> None:
        text = sections.get(name)
        if text is None and not generated:
            return
        used.add(name)
        out.extend([f"## {name}", ""])
        if generated:
            out.extend(generated + [""])
        if text is not None:
            out.extend([markdown_of_docstring(text), ""])

    section("Description")

    act_table = None
    if hasattr(act, "low") and int(np.prod(act.shape)) <= _MAX_ROWS:
        extra = None
        head = "| index | low | high |"
        rule = "|---|---|---|"
        if limits is not None and np.size(limits) == int(np.prod(act.shape)):
            extra = [_number(v) for v in np.ravel(limits)]
            head = "| index | low | high | times the torque limit [N m] |"
            rule = "|---|---|---|---|"
        act_table = [f"`{act}`:", "", head, rule] + _box_rows(act, None, extra)
    section("Action Space", act_table)

    obs_table = None
    if hasattr(obs, "low") and int(np.prod(obs.shape)) <= _MAX_ROWS:
        if obs_names is not None:
            obs_table = [f"`{obs}`:", "", "| index | element | low | high |", "|---|---|---|---|"] + \
                _box_rows(obs, obs_names, None)
        else:
            obs_table = [f"`{obs}`:", "", "| index | low | high |", "|---|---|---|"] + _box_rows(obs, None, None)
    section("Observation Space", obs_table)
    section("Rewards")
    section("Starting State")
    end = None
    if steps is not None:
        end = [f"This id: truncated after {steps} steps ({entry.duration:g} s of its task)."]
    section("Episode End", end)

    rows = ["`gym.make(\"{}\", **kwargs)` takes these keyword arguments (the signature of `{}`; *set by the id*: "
            "the value `gym.make` passes unless you give another).".format(env_id, _entry_name(spec.entry_point)),
            "", "| argument | type | default | meaning |", "|---|---|---|---|"]
    for arg in arguments(env_id):
        default = _code(arg.default) if arg.default not in ("", "required") else arg.default
        if arg.value is not None:
            default = f"{_code(arg.value)} *set by the id* (signature: {_code(arg.default)})"
        meaning = _cell(markdown_of_docstring(arg.meaning)) if arg.meaning else "*not described in the docstring*"
        rows.append(f"| `{arg.name}` | {_code(arg.annotation) if arg.annotation else ''} | {default} | {meaning} |")
    section("Arguments", rows)

    info = ["Keys of `info` after `reset(seed=0)` and one step (generated):", "",
            "| key | type | after reset | after step |", "|---|---|---|---|"]
    info += [f"| `{k}` | {_cell(t)} | {r} | {s} |" for k, t, r, s in info_rows(env_id)]
    section("Info", info)

    others = sorted(i for i in gym.registry if i != env_id and _family(i) == _family(env_id))
    history = [f"Other registered versions: {', '.join(f'`{i}`' for i in others)}." if others else
               f"`{env_id}` is the only registered version of this env.",
               "", "The release notes: [CHANGELOG](../changelog.md)."]
    section("Version History", history)
    for name, text in sections.items():
        if name not in used and name not in SECTION_ORDER:
            out.extend([f"## {name}", "", markdown_of_docstring(text), ""])
    return "\n".join(out).rstrip() + "\n"


def _family(env_id: str) -> str:
    return re.sub(r"-v\d+$", "", env_id)


def anchor(env_id: str) -> str:
    """The page's label, for ``{ref}`` links: "env-uwmanip-track-v0"."""
    return "env-" + env_id.lower()
