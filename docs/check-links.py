#!/usr/bin/env python3
"""Checks every internal link and anchor of the built book, offline.

usage: python3 docs/check-links.py [BOOK_DIR]   (default docs/book, after `mdbook build docs`)

Every `href` and `src` of every HTML page that is not an absolute URL (http, https, mailto)
must name a file of the book, and a `#fragment` must be the `id` of an element of that page.
Exits 1 with one line per broken link (page, link, why).

mdbook-linkcheck2 checks files but not fragments, so the book's anchors (the
`/evaluation#rank-significance` kind of link the server makes too) are checked here; the
standard library is enough for HTML that mdBook writes.
"""

import html.parser
import os
import sys
import urllib.parse

EXTERNAL = ("http://", "https://", "mailto:", "data:", "javascript:")
SITE = "/book/"


class Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.links, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("id", "name"):
            if a.get(key):
                self.ids.add(a[key])
        for key in ("href", "src"):
            if a.get(key) is not None:
                self.links.append(a[key])


def main():
    book = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "book"))
    if not os.path.isfile(os.path.join(book, "index.html")):
        sys.exit(f"{book}: no built book (run `mdbook build docs` first)")
    pages = {}
    for root, _, files in os.walk(book):
        for name in files:
            if name.endswith(".html"):
                path = os.path.join(root, name)
                page = Page()
                with open(path, encoding="utf-8") as f:
                    page.feed(f.read())
                pages[path] = page
    broken, checked = [], 0
    for path, page in sorted(pages.items()):
        shown = os.path.relpath(path, book)
        for link in page.links:
            if not link or link.startswith(EXTERNAL):
                continue
            checked += 1
            parsed = urllib.parse.urlsplit(link)
            if parsed.path.startswith("/"):
                # An absolute path is under the book's site-url (book.toml: /book/, where the
                # server serves the same chapters).
                rel = parsed.path[len(SITE):] if parsed.path.startswith(SITE) else None
                if rel is None:
                    broken.append(f"{shown}: {link}: outside the book's site-url {SITE}")
                    continue
                target = os.path.normpath(os.path.join(book, urllib.parse.unquote(rel)))
            elif not parsed.path:
                target = path
            else:
                target = os.path.normpath(
                    os.path.join(os.path.dirname(path), urllib.parse.unquote(parsed.path)))
            if os.path.isdir(target):
                target = os.path.join(target, "index.html")
            if not target.startswith(book + os.sep) and target != book:
                broken.append(f"{shown}: {link}: outside the book")
            elif not os.path.isfile(target):
                broken.append(f"{shown}: {link}: no such file")
            elif parsed.fragment and target.endswith(".html"):
                ids = pages[target].ids if target in pages else set()
                if urllib.parse.unquote(parsed.fragment) not in ids:
                    broken.append(f"{shown}: {link}: no element with id '{parsed.fragment}'")
    for line in broken:
        print(line)
    print(f"{len(pages)} pages, {checked} internal links and anchors, {len(broken)} broken")
    sys.exit(1 if broken else 0)


if __name__ == "__main__":
    main()
