"""``report.html``: the report as one self-contained page, beside ``report.md``.

The page is ``report.md`` rendered to HTML (headings, paragraphs, lists,
tables, code and emphasis), each figure inlined as a ``data:`` URI, and,
for flights, an interactive 3-D view of the trajectories with the obstacles
drawn on a canvas by our own script (``gcs/ui/static/view3d.js``, inlined):
drag to rotate, wheel to zoom, a check box per run to show or hide it.  It
opens offline and requests nothing from the network.
"""

from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

import numpy as np

from mission import Mission

STATIC_DIR = Path(__file__).resolve().parent / "static"
POINTS_PER_VEHICLE = 400
"""Trajectory samples per vehicle and run in the 3-D view at most."""
POINTS_IN_ALL = 200_000
"""Trajectory samples of the 3-D view in all at most (the file stays a few MB at 100 vehicles and 5 runs)."""
IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")
LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`]+)`")
BOLD = re.compile(r"\*\*([^*]+)\*\*")
ITALIC = re.compile(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])")
STYLE = """
body { font: 15px/1.5 system-ui, sans-serif; max-width: 1180px; margin: 1em auto; padding: 0 1em; color: #1d232b; }
table { border-collapse: collapse; margin: .6em 0; font-size: 13px; }
th, td { border: 1px solid #ccd; padding: 2px 7px; text-align: right; }
th { background: #eef1f5; } td:first-child, th:first-child { text-align: left; }
code { background: #f1f3f6; padding: 0 3px; border-radius: 3px; font-size: 90%; }
img { max-width: 100%; border: 1px solid #e3e6ea; margin: .4em 0; }
#view3d { border: 1px solid #ccd; background: #fff; cursor: grab; width: 100%; height: 560px; display: block; }
#runs3d label { margin-right: 1.2em; white-space: nowrap; }
.swatch { display: inline-block; width: 12px; height: 12px; margin-right: 4px; vertical-align: -1px; }
"""


def _inline(text: str, base: Path) -> str:
    """One line of Markdown's inline marks as HTML: images (inlined), links, code, bold, italics."""
    parts, last = [], 0
    for m in IMAGE.finditer(text):
        parts.append(_marks(text[last:m.start()]))
        parts.append(_image(m.group(1), base / m.group(2)))
        last = m.end()
    parts.append(_marks(text[last:]))
    return "".join(parts)


def _marks(text: str) -> str:
    codes: list[str] = []

    def keep(m):
        codes.append(f"<code>{html.escape(m.group(1))}</code>")
        return f"\0{len(codes) - 1}\0"
    text = html.escape(CODE.sub(keep, text), quote=False)
    text = LINK.sub(lambda m: f'<a href="{html.escape(m.group(2))}">{m.group(1)}</a>', text)
    text = BOLD.sub(r"<strong>\1</strong>", text)
    text = ITALIC.sub(r"<em>\1</em>", text)
    return re.sub("\0(\\d+)\0", lambda m: codes[int(m.group(1))], text)


def _image(alt: str, path: Path) -> str:
    if not path.is_file():
        return f"<em>(figure {html.escape(path.name)} is missing)</em>"
    kind = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg"}.get(path.suffix, "image/png")
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:{kind};base64,{data}">'


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_html(text: str, base: Path) -> str:
    """The Markdown of our reports as HTML; figures under ``base`` are inlined."""
    out: list[str] = []
    lines = text.splitlines()
    i, para, items = 0, [], []

    def flush():
        if para:
            out.append(f"<p>{_inline(' '.join(para), base)}</p>")
            para.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{_inline(t, base)}</li>" for t in items) + "</ul>")
            items.clear()
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            flush()
        elif stripped.startswith("#"):
            flush()
            level = min(len(stripped) - len(stripped.lstrip("#")), 6)
            out.append(f"<h{level}>{_inline(stripped[level:].strip(), base)}</h{level}>")
        elif stripped.startswith("|") and i + 1 < len(lines) and re.fullmatch(r"\|?[\s:|-]+\|?", lines[i + 1].strip()):
            flush()
            head = "".join(f"<th>{_inline(c, base)}</th>" for c in _cells(stripped))
            rows, i = [], i + 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append("<tr>" + "".join(f"<td>{_inline(c, base)}</td>" for c in _cells(lines[i])) + "</tr>")
                i += 1
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>")
            continue
        elif stripped.startswith(("- ", "* ")):
            if para:
                flush()
            items.append(stripped[2:])
        elif items and line.startswith("  "):
            items[-1] += " " + stripped
        else:
            if items:
                flush()
            para.append(stripped)
        i += 1
    flush()
    return "\n".join(out)


def trajectories(records: dict, mission: Mission) -> dict:
    """The 3-D view's data: per run each vehicle's path (subsampled), the leader's, and the obstacles."""
    runs = {}
    n = len(mission.vehicles)
    per = max(20, min(POINTS_PER_VEHICLE, POINTS_IN_ALL // max(1, n * len(records))))
    for name, rec in records.items():
        k = len(rec.time)
        pick = np.unique(np.linspace(0, k - 1, min(per, k)).round().astype(int)) if k else np.zeros(0, int)
        pos = np.round(rec.position[pick], 2)
        runs[name] = {
            "vehicles": [[[None if not np.isfinite(x) else float(x) for x in p] for p in pos[:, j]] for j in range(n)],
            "leader": np.round(rec.leader[pick], 2).tolist(),
        }
    return {
        "names": [v.label for v in mission.vehicles],
        "obstacles": [{"center": list(map(float, o.center_m)), "radius": float(o.radius_m),
                       "barrier": float(o.radius_m) + mission.safety.margin_m} for o in mission.obstacles],
        "runs": runs,
    }


def document(markdown: str, base: Path, title: str, view3d: dict | None = None) -> str:
    """The whole ``report.html``: the report and, with ``view3d`` (:func:`trajectories`), the 3-D view after
    its first table (the summary)."""
    body = markdown_html(markdown, base)
    view = ""
    if view3d is not None:
        data = json.dumps(view3d, separators=(",", ":")).replace("</", "<\\/")
        script = (STATIC_DIR / "view3d.js").read_text(encoding="utf-8")
        view = ("<h2>Trajectories in 3-D</h2><p>Drag to rotate, wheel to zoom, double-click to reset; the check boxes "
                "show or hide each run.  Grey spheres are the obstacles, dashed rings their barriers (radius plus "
                "the safety margin); the black dashed line is the leader's reference.</p>"
                '<div id="runs3d"></div><canvas id="view3d"></canvas>'
                f'<script type="application/json" id="data3d">{data}</script><script>{script}</script>')
    after = body.find("</table>")  # after the summary table
    after = after + len("</table>") if after >= 0 else 0
    body = body[:after] + view + body[after:]
    return (f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{STYLE}</style></head><body>\n{body}\n</body></html>\n")
