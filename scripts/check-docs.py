#!/usr/bin/env python3
"""Internal links of the book (docs/src) and of the top-level markdown files.

Fails (exit 1) on a relative link to a file that does not exist, to a heading anchor the target
page does not have, or, inside docs/src, to anything outside docs/src (the built book would not
have it: name repository files as `code` instead). Every page must be listed in SUMMARY.md, and
every SUMMARY.md entry must exist. External links (http:, https:, mailto:) are not fetched.

Anchors follow mdBook's and GitHub's rule for headings: the heading's text without markup,
lower-cased, letters, digits, '-' and '_' kept, spaces turned into '-', everything else dropped;
a repeated heading gets -1, -2, ...

    python3 scripts/check-docs.py          # from anywhere in the repository
"""

import os
import re
import sys
import unicodedata

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
BOOK = os.path.join(ROOT, "docs", "src")
TOP = ["README.md", "CHANGELOG.md"]

FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
# [text](target) and ![alt](target), target up to the first space or ')'; reference-style
# definitions "[name]: target".
INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
HTML_ID = re.compile(r"""<[a-zA-Z][^>]*\bid=["']([^"']+)["']""")


def strip_code_spans(line):
    return re.sub(r"`+[^`]*`+", "", line)


def prose_lines(text):
    """(line number, line) outside fenced code blocks."""
    fenced = None
    for n, line in enumerate(text.split("\n"), 1):
        m = FENCE.match(line)
        if m:
            if fenced is None:
                fenced = m.group(1)
            elif line.strip().startswith(fenced):
                fenced = None
            continue
        if fenced is None:
            yield n, line


def heading_text(raw):
    t = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", raw)  # links and images: their text
    t = re.sub(r"<[^>]+>", "", t)  # inline HTML
    t = t.replace("`", "")
    t = re.sub(r"(\*\*|__|\*|_)(?=\S)(.+?)(?<=\S)\1", r"\2", t)  # emphasis
    return t


def normalize(text):
    out = []
    for ch in text:
        if ch.isalnum() or ch in "-_":
            out.append(ch.lower())
        elif ch.isspace():
            out.append("-")
        elif unicodedata.category(ch).startswith("M"):
            out.append(ch)
    return "".join(out)


_anchors = {}


def anchors(path):
    if path not in _anchors:
        seen = {}
        found = set()
        with open(path, encoding="utf-8") as f:
            text = f.read()
        for _, line in prose_lines(text):
            m = HEADING.match(line)
            if m:
                base = normalize(heading_text(m.group(2)))
                k = seen.get(base, 0)
                seen[base] = k + 1
                found.add(base if k == 0 else f"{base}-{k}")
            for hid in HTML_ID.findall(line):
                found.add(hid)
        _anchors[path] = found
    return _anchors[path]


def links(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    for n, line in prose_lines(text):
        line = strip_code_spans(line)
        if line.lstrip().startswith("<!--"):
            continue
        for m in INLINE.finditer(line):
            yield n, m.group(1)
        m = REFDEF.match(line)
        if m:
            yield n, m.group(1)


def check_file(path, in_book, errors):
    rel = os.path.relpath(path, ROOT)
    here = os.path.dirname(path)
    for n, target in links(path):
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
            continue  # http:, https:, mailto:
        file_part, _, anchor = target.partition("#")
        dest = path if file_part == "" else os.path.normpath(os.path.join(here, file_part))
        where = f"{rel}:{n}: {target}"
        if in_book and not (dest == BOOK or dest.startswith(BOOK + os.sep)):
            errors.append(f"{where}: leaves docs/src (the built book would not have it; name the file as `code`)")
            continue
        if not os.path.exists(dest):
            errors.append(f"{where}: no such file")
            continue
        if anchor:
            if not dest.endswith(".md"):
                errors.append(f"{where}: an anchor into a file that is not markdown")
            elif anchor not in anchors(dest):
                errors.append(f"{where}: {os.path.relpath(dest, ROOT)} has no heading with anchor #{anchor}")


def book_pages():
    pages = []
    for d, _, files in os.walk(BOOK):
        pages += [os.path.join(d, f) for f in files if f.endswith(".md")]
    return sorted(pages)


def main():
    errors = []
    summary = os.path.join(BOOK, "SUMMARY.md")
    if not os.path.exists(summary):
        errors.append("docs/src/SUMMARY.md: missing")
    else:
        listed = {os.path.normpath(os.path.join(BOOK, t.partition("#")[0])) for _, t in links(summary) if not t.startswith("#")}
        for page in book_pages():
            if page != summary and page not in listed:
                errors.append(f"{os.path.relpath(page, ROOT)}: not listed in docs/src/SUMMARY.md")
    for page in book_pages():
        check_file(page, True, errors)
    for top in TOP:
        p = os.path.join(ROOT, top)
        if os.path.exists(p):
            check_file(p, False, errors)
    for e in errors:
        print(e, file=sys.stderr)
    pages = len(book_pages())
    if errors:
        print(f"check-docs: {len(errors)} broken link(s)", file=sys.stderr)
        return 1
    print(f"check-docs: {pages} book pages and {', '.join(t for t in TOP if os.path.exists(os.path.join(ROOT, t)))}: every internal link and anchor resolves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
