"""A tiny document model rendered both as Markdown and as a self-contained HTML page.

Blocks: headings, paragraphs, tables, figures (PNG files, embedded in the HTML
as base64 so the page stands alone) and lists. No templating engine and no
Markdown parser are needed: both renderings come from the same blocks.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

__all__ = ["Document"]

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1, h2, h3 { color: #1a3d6d; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #eef2f7; }
tr.ok td:last-child { color: #17663a; } tr.no td:last-child { color: #a31515; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


class Document:
    def __init__(self, title: str, root: Path):
        self.title = title
        self.root = Path(root).resolve()
        self.blocks: list[tuple] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def bullets(self, items) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, header, rows, classes=None) -> None:
        self.blocks.append(("table", list(header), [list(map(str, r)) for r in rows], classes))

    def figure(self, path: Path, caption: str) -> None:
        self.blocks.append(("fig", Path(path).resolve(), caption))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    # ------------------------------------------------------------------ renderers

    def markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif kind == "p":
                out += [b[1], ""]
            elif kind == "ul":
                out += [f"* {item}" for item in b[1]] + [""]
            elif kind == "code":
                out += ["```", b[1], "```", ""]
            elif kind == "table":
                header, rows = b[1], b[2]
                esc = [[c.replace("|", "\\|").replace("\n", " ") for c in r] for r in [header] + rows]
                out.append("| " + " | ".join(esc[0]) + " |")
                out.append("|" + "|".join("---" for _ in header) + "|")
                out += ["| " + " | ".join(r) + " |" for r in esc[1:]]
                out.append("")
            elif kind == "fig":
                try:
                    rel = b[1].relative_to(self.root).as_posix()
                except ValueError:
                    rel = b[1].as_posix()
                out += [f"![{b[2]}]({rel})", "", f"*{b[2]}*", ""]
        return "\n".join(out)

    def html(self) -> str:
        e = html.escape
        out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>", f"<title>{e(self.title)}</title>",
               f"<style>{_CSS}</style></head><body>", f"<h1>{e(self.title)}</h1>"]
        for b in self.blocks:
            kind = b[0]
            if kind == "h":
                out.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
            elif kind == "p":
                out.append(f"<p>{_inline(b[1])}</p>")
            elif kind == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
            elif kind == "code":
                out.append(f"<pre><code>{e(b[1])}</code></pre>")
            elif kind == "table":
                header, rows, classes = b[1], b[2], b[3]
                out.append("<table><tr>" + "".join(f"<th>{e(c)}</th>" for c in header) + "</tr>")
                for i, r in enumerate(rows):
                    cls = f" class='{classes[i]}'" if classes and classes[i] else ""
                    out.append(f"<tr{cls}>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>")
                out.append("</table>")
            elif kind == "fig":
                path = b[1]
                data = base64.b64encode(path.read_bytes()).decode()
                mime = "image/gif" if path.suffix == ".gif" else "image/png"
                out.append(f"<figure><img src='data:{mime};base64,{data}' alt='{e(b[2])}'>"
                           f"<figcaption>{e(b[2])}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out)


def _inline(text: str) -> str:
    """Escape, then render `code` spans."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
