"""MkDocs hook: expand ``<!-- api: PACKAGE -->`` into one mkdocstrings block per module.

An API page names its package only (``<!-- api: activemount.sweep -->``); the hook lists the
package's modules from the source tree when the site is built, so the page follows the
package's modules as they are added, split or renamed.  The package's own docstring comes
first (its job and public API), then every public submodule (no leading ``_``) in name
order, each with its members.  ``<!-- api: activemount -->`` lists the flat modules of the
top-level package (the foundations).  Subpackages get their own pages, except those named in
``<!-- api: PACKAGE +SUB -->`` (e.g. a study inside ``studies``), which are expanded inline.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

#: Where packages are looked up, relative to mkdocs.yml (set by ``on_config``).
ROOTS: tuple[Path, ...] = (Path("src"), Path("."))
MARKER = re.compile(r"^<!-- api: ([\w.]+)((?: \+\w+)*) -->$", re.MULTILINE)
#: A Sphinx role before inline code in a rendered docstring (``:func:`x``` renders as
#: ":func:" and then ``x`` as code): the role's text is dropped, the code stays.
SPHINX_ROLE = re.compile(r":(?:py:)?(?:func|meth|mod|class|attr|data|obj|exc|const):(?=<code>)")


def _folder(package: str) -> Path:
    for root in ROOTS:
        folder = root.joinpath(*package.split("."))
        if (folder / "__init__.py").is_file():
            return folder
    raise ValueError(f"api hook: no package {package!r} under {', '.join(map(str, ROOTS))}")


def _modules(package: str, inline: tuple[str, ...]) -> list[str]:
    folder = _folder(package)
    names = []
    for path in sorted(folder.iterdir()):
        name = path.stem if path.suffix == ".py" else path.name
        if name.startswith("_"):
            continue
        if path.suffix == ".py":
            names.append(f"{package}.{name}")
        elif (path / "__init__.py").is_file() and name in inline:
            names.append(f"{package}.{name}")
            names.extend(_modules(f"{package}.{name}", ()))
    return names


def _block(name: str, members: bool) -> str:
    options = "" if members else "\n    options:\n      members: false"
    return f"::: {name}{options}\n"


def _expand(match: re.Match) -> str:
    package = match.group(1)
    inline = tuple(s.strip()[1:] for s in match.group(2).split()) if match.group(2) else ()
    blocks = [_block(package, members=False)]
    blocks += [_block(module, members=True) for module in _modules(package, inline)]
    return "\n".join(blocks)


#: Docstring warnings in sources the documentation does not own, as (source file, words of
#: the warning): ``mkdocs build --strict`` logs them as INFO until they are fixed there.
#: Fix the docstring, then delete its line here; the build says which lines match nothing.
KNOWN_DOCSTRING_WARNINGS: tuple[tuple[str, str], ...] = ()


class _KnownWarnings(logging.Filter):
    """Log the known docstring warnings as INFO (counted, so stale entries are reported)."""

    def __init__(self):
        super().__init__()
        self.seen: set[tuple[str, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno == logging.WARNING:
            text = record.getMessage()
            for known in KNOWN_DOCSTRING_WARNINGS:
                if known[0] in text and known[1] in text:
                    self.seen.add(known)
                    record.levelno, record.levelname = logging.INFO, "INFO"
                    record.msg, record.args = f"known docstring warning: {text}", ()
        return True


_FILTER = _KnownWarnings()


def _install_filter() -> None:
    """Filter at the loggers themselves (a logger's filter sees only its own records): griffe's
    and every plugin's, which exist once the plugins are loaded."""
    names = [name for name in logging.Logger.manager.loggerDict
             if name.startswith(("griffe", "mkdocs.plugins."))]
    for name in ("griffe", *names):
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)


def on_post_build(config):
    """Say which known warnings no longer occur (their lines can go)."""
    stale = [k for k in KNOWN_DOCSTRING_WARNINGS if k not in _FILTER.seen]
    for file, words in stale:
        logging.getLogger("mkdocs.hooks.api").info(
            "known docstring warning no longer seen, delete its line in docs/_hooks/api.py: "
            "%s: %s", file, words)


def on_config(config):
    """Look packages up relative to mkdocs.yml, wherever mkdocs runs; filter known warnings."""
    global ROOTS
    _install_filter()
    base = Path(config.config_file_path).parent
    ROOTS = (base / "src", base)
    return config


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Expand every API marker of the page."""
    return MARKER.sub(_expand, markdown)


def on_page_content(html: str, page, config, files) -> str:
    """Drop the Sphinx roles some docstrings use (``:func:``, ``:mod:``, ...) before their code."""
    return SPHINX_ROLE.sub("", html)
