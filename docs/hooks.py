"""MkDocs hook: the committed study results (studies/results/<study>/...) as files of the site, under
results/<study>/..., so that the result pages show the figures the studies wrote without a copy in docs/."""

from __future__ import annotations

from pathlib import Path

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.structure.files import File, Files

RESULTS = Path(__file__).resolve().parent.parent / "studies" / "results"
SHOWN = {".png", ".csv"}


def on_files(files: Files, config: MkDocsConfig) -> Files:
    """Add every committed figure and table of studies/results to the site."""
    for path in sorted(RESULTS.rglob("*")):
        if path.suffix in SHOWN:
            uri = f"results/{path.relative_to(RESULTS).as_posix()}"
            files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files
