"""Serve MathJax from the site itself: copies MathJax 3's `tex-svg.js` (one file, no web
fonts: SVG output) from the `mathjax` package of the `docs` extra into the site as
`javascripts/mathjax/tex-svg.js`, so that no page fetches anything from a CDN."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

TARGET = "javascripts/mathjax/tex-svg.js"


def _source() -> Path:
    try:
        path = Path(str(resources.files("mathjax") / "static" / "mathjax" / "es5" / "tex-svg.js"))
    except ModuleNotFoundError as e:
        raise PluginError(
            "MathJax is missing: install the docs extra (bash scripts/setup.sh docs)"
        ) from e
    if not path.is_file():
        raise PluginError(f"MathJax is missing: no {path}")
    return path


def on_files(files: Files, config: MkDocsConfig) -> Files:
    files.append(File.generated(config, TARGET, abs_src_path=str(_source())))
    return files
