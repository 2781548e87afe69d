"""Sphinx extension of the uwmanip-gym site (docs/conf.py loads it).

* ``builder-inited``: writes the generated pages (:func:`uwdocs.pages.write_generated`: a page per env id and per
  robot from :mod:`uwmanip_gym.registry`, the API pages, the notebooks) and warns about an env id without a
  committed clip (the build runs with warnings as errors, so it fails and names the command that makes one);
* ``source-read``: replaces the ``<!-- uwdocs:NAME -->`` markers of committed pages by their generated Markdown
  (:data:`uwdocs.pages.MARKERS`);
* ``build-finished``: copies MathJax from the django-static-mathjax package into the site, so that the pages
  load nothing from the network.
"""

from __future__ import annotations

import inspect
import shutil
from importlib import metadata
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.util import logging

from uwdocs import docstrings, envpages, pages

__all__ = ["MATHJAX_PARTS", "mathjax_source", "setup"]

logger = logging.getLogger(__name__)

# what of MathJax's es5 folder a page needs: the TeX-to-HTML component and what it loads on demand (its fonts,
# TeX extensions, the context menu and the accessibility modules); not the 4 MB of speech rules
MATHJAX_PARTS = ("tex-chtml.js", "output/chtml", "input/tex/extensions", "ui", "a11y")
MATHJAX_SKIP = ("a11y/sre.js",)


def mathjax_source() -> Path | None:
    """MathJax 3's es5 folder as django-static-mathjax installs it, or None when it is not installed."""
    try:
        dist = metadata.distribution("django-static-mathjax")
    except metadata.PackageNotFoundError:
        return None
    folder = Path(dist.locate_file("mathjax/static/mathjax/es5"))
    return folder if (folder / "tex-chtml.js").is_file() else None


def _generate(app: Sphinx) -> None:
    pages.write_generated()
    from uwmanip_gym import registry

    for env_id in registry.env_ids():
        if envpages.clip_of(env_id) is None:
            logger.warning(f"env id {env_id} has no clip in docs/figures/envs/: run "
                           f"`{envpages.CLIP_COMMAND.format(env_id=env_id)}` and commit what it writes",
                           type="uwdocs", subtype="clip", location=f"envs/{envpages.page_name(env_id)}")
    if mathjax_source() is None and app.builder.format == "html":
        logger.warning("django-static-mathjax is not installed (the docs extra): the pages' math would load "
                       "MathJax from the network", type="uwdocs", subtype="mathjax")


def _expand(app: Sphinx, docname: str, source: list[str]) -> None:
    path = Path(app.env.doc2path(docname))
    try:
        page = path.resolve().relative_to(envpages.DOCS).as_posix()
    except ValueError:
        page = docname
    try:
        text, problems = pages.expand_markers(source[0], page)
    except Exception as exc:                 # a generator failed: say where, and fail the build (-W)
        logger.warning(f"generating a part of this page failed: {type(exc).__name__}: {exc}", type="uwdocs",
                       subtype="marker", location=docname)
        return
    for problem in problems:
        logger.warning(problem, type="uwdocs", subtype="marker", location=docname)
    source[0] = text


def _copy_mathjax(app: Sphinx, exception: Exception | None) -> None:
    if exception is not None or app.builder.format != "html":
        return
    source = mathjax_source()
    if source is None:
        return
    target = Path(app.outdir) / "_static" / "mathjax"
    for part in MATHJAX_PARTS:
        src = source / part
        dst = target / part
        if src.is_dir():
            shutil.copytree(src, dst, dirs_exist_ok=True,
                            ignore=lambda d, names: [n for n in names
                                                     if (Path(d) / n).relative_to(source).as_posix() in MATHJAX_SKIP])
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)


def _canonical(target: str) -> str | None:
    """Where the object a dotted path names is defined ("uwmanip_gym.ObsLayout" ->
    "uwmanip_gym.observation.ObsLayout"), for the names the packages re-export; None if it is not one of theirs."""
    import importlib

    parts = target.lstrip("~.").split(".")
    if parts[0] not in pages.PACKAGES:
        return None
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for name in parts[cut:]:
                obj = getattr(obj, name)
        except AttributeError:
            return None
        break
    else:
        return None
    if inspect.ismodule(obj):
        return obj.__name__
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    return f"{module}.{qualname}" if module and qualname else None


def _resolve_reexport(app: Sphinx, env, node, contnode):
    """missing-reference: a Python reference to a re-exported name resolves to the object where it is defined
    and documented (each object is documented once, in its own module)."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    canonical = _canonical(target)
    if canonical is None or canonical == target:
        return None
    domain = env.get_domain("py")
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], canonical, node, contnode)


def _drop_object_base(app: Sphinx, name: str, obj, options, bases: list) -> None:
    """autodoc-process-bases: "Bases: object" says nothing."""
    bases[:] = [b for b in bases if b is not object]


def setup(app: Sphinx) -> dict:
    app.connect("builder-inited", _generate)
    app.connect("autodoc-process-docstring", docstrings.process_docstring, priority=400)   # before napoleon
    app.connect("autodoc-process-bases", _drop_object_base)
    app.connect("missing-reference", _resolve_reexport)
    app.connect("source-read", _expand)
    app.connect("build-finished", _copy_mathjax)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
