"""MkDocs hook: the site serves a few repository folders that lie outside ``docs/``.

The pages link to them as they lie in the repository (``../benchmarks/results/fidelity_a2.png``
from ``docs/fidelity.md``), so the same Markdown reads right on a forge and in the site. MkDocs
only serves files under ``docs/``; this hook adds each file of :data:`SERVED` to the site's files
(from where it is, no copy in the repository) under the same relative path without the leading
``../``, and rewrites the pages' links to match before MkDocs validates them. A link to a file of a
served folder that does not exist is left alone, so ``mkdocs build --strict`` still reports it.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File

# folder (relative to the repository root) -> the file names it serves
SERVED = {"benchmarks/results": "*.png", "notebooks": "*.ipynb"}

_LINK = re.compile(r"(\]\()([^)\s]+)")


def _root(config) -> Path:
    return Path(config["config_file_path"]).resolve().parent


def on_files(files, config):
    root = _root(config)
    for folder, pattern in SERVED.items():
        for path in sorted((root / folder).glob(pattern)):
            files.append(File.generated(config, f"{folder}/{path.name}", abs_src_path=str(path)))
    return files


def on_page_markdown(markdown, page, config, files):
    here = posixpath.dirname(page.file.src_uri)

    def fix(m):
        target = m.group(2)
        if "://" in target or target.startswith(("#", "/")):
            return m.group(0)
        path, _, anchor = target.partition("#")
        resolved = posixpath.normpath(posixpath.join("docs", here, path))  # from the repository root
        if (
            not any(resolved.startswith(folder + "/") for folder in SERVED)
            or files.get_file_from_path(resolved) is None
        ):
            return m.group(0)
        new = posixpath.relpath(resolved, here or ".")
        return m.group(1) + new + (f"#{anchor}" if anchor else "")

    return _LINK.sub(fix, markdown)
