"""mkdocs hooks of the bladejax site (mkdocs.yml `hooks:`).

The reproduction, the studies and the benchmark log live outside docs/ (REPRODUCTION.md,
STUDIES.md, benchmarks/RESULTS.md and benchmarks/LOG.md at their places in the repository, where the scripts that
write them expect them), so they are added as pages here rather than copied. Their links are
written relative to their place in the repository; each is rewritten relative to its page on
the site, and a link to a repository file that is not on the site (a script, a test) becomes
the file's name in code. A link to nothing is left as it is, for `mkdocs build --strict` to
report.
"""

import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent

#: repository path → page of the site (src_uri) for the files that live outside docs/
EXTERNAL_PAGES = {
    "REPRODUCTION.md": "reproduction.md",
    "STUDIES.md": "studies.md",
    "benchmarks/RESULTS.md": "benchmarks.md",
    "benchmarks/LOG.md": "benchmarks-log.md",
}
_SITE_OF_REPO = {**EXTERNAL_PAGES, "MODEL.md": "model.md", "README.md": "index.md"}
_REPO_OF_PAGE = {page: repo for repo, page in EXTERNAL_PAGES.items()}

_LINK = re.compile(r"(!?)\[([^\]\n]*)\]\(([^)\s]+)\)")


def on_files(files, config):
    for repo_path, page in EXTERNAL_PAGES.items():
        files.append(File.generated(config, page, abs_src_path=str(ROOT / repo_path)))
    return files


def _site_path(repo_path: str, site_files: set) -> str | None:
    """The src_uri on the site of a repository path, or None if it is not on the site."""
    if repo_path in _SITE_OF_REPO:
        return _SITE_OF_REPO[repo_path]
    if repo_path.startswith("docs/") and repo_path[len("docs/"):] in site_files:
        return repo_path[len("docs/"):]
    return None


def rewrite_links(markdown: str, page_src_uri: str, site_files: set) -> str:
    """Links of a page written relative to its repository file, rewritten for the site."""
    repo_file = _REPO_OF_PAGE.get(page_src_uri, "docs/" + page_src_uri)
    repo_dir = posixpath.dirname(repo_file)
    page_dir = posixpath.dirname(page_src_uri)

    def fix(match):
        bang, text, target = match.groups()
        if re.match(r"^[a-z][a-z0-9+.-]*:|^#|^/", target):  # a URL, an anchor, absolute
            return match.group(0)
        path, _, anchor = target.partition("#")
        repo_path = posixpath.normpath(posixpath.join(repo_dir, path))
        on_site = _site_path(repo_path, site_files)
        if on_site is None and not (ROOT / repo_path).exists():
            return match.group(0)  # a broken link: left for `mkdocs build --strict` to report
        if on_site is None:
            # not on the site: name the repository file instead of linking to nothing
            if text.strip("`") in (path, repo_path):
                return f"`{repo_path}`"
            return f"{text} (`{repo_path}`)"
        rel = posixpath.relpath(on_site, page_dir or ".")
        return f"{bang}[{text}]({rel}{'#' + anchor if anchor else ''})"

    # leave fenced code alone: split on fences, rewrite the even (outside) parts only
    parts = re.split(r"(^(?:```|~~~).*?^(?:```|~~~)[^\n]*$)", markdown, flags=re.M | re.S)
    return "".join(p if i % 2 else _LINK.sub(fix, p) for i, p in enumerate(parts))


def on_page_markdown(markdown, page, config, files):
    site_files = {f.src_uri for f in files}
    return rewrite_links(markdown, page.file.src_uri, site_files)
