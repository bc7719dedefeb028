"""mkdocs hooks of the documentation site (``mkdocs.yml``; ``python3 tasks.py docs`` builds it).

- Anchors are GitHub's: the pages are also read on the repository's web view, whose heading
  anchors keep every hyphen (``softfmu bench --peers`` gives ``softfmu-bench---peers``), so the
  site's headings get the same ids and one link works in both.
- A link that leaves ``docs/`` (``../examples/fmpy_master.py``, ``../README.md``) must name a
  file of the repository (a warning otherwise, an error with ``--strict``); the site has no copy
  of those files, so it shows the link's text with the file's path instead of a dead link.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

log = logging.getLogger("mkdocs.hooks.softfmu")

FENCE = re.compile(r"^```.*?^```[^\n]*$", re.S | re.M)
OUTSIDE = re.compile(r"(?<!!)\[([^\]]*)\]\((\.\./[^)\s#]*)(#[^)\s]*)?\)")


def github_slug(value: str, separator: str = "-") -> str:
    """GitHub's heading anchor: lower case, markup and punctuation dropped, each space a hyphen
    (runs of hyphens kept)."""
    h = re.sub(r"<[^>]+>", "", value)  # the toc extension passes the heading's HTML text
    h = re.sub(r"[`*_]", "", h.strip().lower())
    return re.sub(r"[^\w\- ]", "", h).replace(" ", separator)


def on_config(config: Any) -> Any:
    toc = config["mdx_configs"].setdefault("toc", {})
    toc["slugify"] = github_slug
    if "toc" not in config["markdown_extensions"]:
        config["markdown_extensions"].append("toc")
    return config


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    root = Path(config["config_file_path"]).resolve().parent
    here = Path(page.file.abs_src_path).parent

    def outside(m: re.Match[str]) -> str:
        target = (here / m[2]).resolve()
        if not target.is_relative_to(root) or not target.exists():
            log.warning(
                "Doc file '%s' links to '%s', which is not a file of the repository.", page.file.src_uri, m[2]
            )
            return m[0]
        rel = target.relative_to(root).as_posix() + ("/" if target.is_dir() else "")
        return m[1] if rel in m[1] else f"{m[1]} (`{rel}` in the repository)"

    parts, last = [], 0
    for f in FENCE.finditer(markdown):  # links inside code blocks are text
        parts += [OUTSIDE.sub(outside, markdown[last : f.start()]), f[0]]
        last = f.end()
    parts.append(OUTSIDE.sub(outside, markdown[last:]))
    return "".join(parts)
