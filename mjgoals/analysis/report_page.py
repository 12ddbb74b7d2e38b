"""``DIR/report.html``: one self-contained page per run directory and per sweep directory.

The page shows what is in the directory when it is written (``mjgoals figures`` and
``mjgoals video`` rewrite it at their end):

- **run** (``config.toml``): the summary numbers (``summary.json``), the paper-claims table
  (``report.json``, from ``mjgoals report``), the mosaic video playing inline and every per-goal
  video (``videos/``), every figure with its caption and a link to its numbers (``figures/``),
  the recall evaluation (``evaluation.csv``) and the resolved config (``config.toml``);
- **sweep** (``sweep_spec.json``): the aggregate table (``sweep.json``), the claims table, the
  sweep figures and a link to every run's own ``report.html`` (written too), and the spec.

A part that is missing is a one-line note on the page, not an error. Everything read from the
directory is HTML-escaped; every link is a relative path inside the directory, there is no
script, no external style sheet and nothing fetched from the network, so the page opens straight
from disk (``file://``) and keeps working when the directory is copied elsewhere.
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
import time
from html.parser import HTMLParser
from pathlib import Path
from typing import Any
from urllib.parse import quote

from mjgoals.errors import UserError
from mjgoals.run.rundir import MAX_JSON_BYTES, atomic_write, child_dir, read_json, read_text

PAGE = "report.html"
VERDICT_CLASS = {"holds": "ok", "does not hold": "bad", "not measurable": "na"}
SWEEP_CAPTIONS = {
    "competence_curves": "Mean competence (mean ψ over goals) against timestep per grid point: "
    "the mean over seeds, the interquartile band and the min–max band.",
    "convergence_times": "Time to convergence per grid point over seeds (box, one dot per "
    "converged run; the count that did not converge).",
    "paired_convergence": "Seed by seed, the time to convergence at one grid point against "
    "the other.",
}
VIDEO_NOTE = (
    "Each goal's skill is recalled from the rest posture with the learnt readout only (no "
    "exploration noise, no learning). Left: the body from above, framed to its full reach; "
    "touched sensors lit from grey through orange to red by their activation; green halos mark "
    "the goal's target touch. Right: the 30 sensors as a strip, target against now. The match "
    "label and a green border appear at the step of the match; the last posture is held 1 s."
)
VIDEO_NOTE_3D = (
    "Each goal's skill is recalled from the rest posture with the learnt readout only (no "
    "exploration noise, no learning). Left: the body in 3D through its fixed camera; taxels lit "
    "from grey through orange to red by their activation (and grown with it); green halos mark "
    "the goal's target touch. Right: the touch per body part (target against now), the colour "
    "legend and the target against now on the 2-D body map, which shows the taxels the camera "
    "cannot see. The match label and a green border appear at the step of the match; the last "
    "posture is held 1 s."
)
STYLE = """
body{font-family:system-ui,sans-serif;max-width:1200px;margin:0 auto;padding:0 1em 3em;
color:#1d2330;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccd;
padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ccd;padding:.25em .6em;
text-align:left;vertical-align:top}th{background:#eef0f5}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.note{color:#6b5a1e;background:#fff7da;border:1px solid #eadca0;padding:.4em .7em;
display:inline-block}
.meta{color:#667}
.ok{color:#0b6b2b;font-weight:bold}.bad{color:#a3161b;font-weight:bold}.na{color:#666}
video{max-width:100%;background:#222}
.mosaic video{width:100%}
.goals{display:grid;grid-template-columns:repeat(auto-fill,minmax(360px,1fr));gap:1em}
.goals figure{margin:0}
figure{margin:1.4em 0}figure img{max-width:100%;border:1px solid #ccd}
figcaption{font-size:.92em;color:#333;margin-top:.3em}
pre{background:#f5f6f8;border:1px solid #dde;padding:.8em;overflow:auto;font-size:.85em}
nav a{margin-right:1em}
"""


# ----------------------------------------------------------------------------- small helpers
def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _href(rel: str) -> str:
    """A relative path as an escaped URL attribute value."""
    return _e(quote(rel, safe="/-_.~"))


def _note(text: str) -> str:
    return f"<p class='note'>{_e(text)}</p>"


def _read_json(path: Path) -> tuple[Any, str | None]:
    """(parsed JSON, None) or (None, a one-line reason)."""
    if not path.is_file():
        return None, f"{path.name} is missing"
    try:  # the run directory's reader layer: a regular file, bounded, standard JSON
        return read_json(path), None
    except UserError as exc:
        return None, f"{path.name} cannot be read ({' '.join(str(exc).split())})"


def _fmt(value: Any) -> str:
    """A number or value for a table cell (escaped)."""
    if isinstance(value, bool) or value is None:
        return _e("-" if value is None else str(value).lower())
    if isinstance(value, int):
        return _e(f"{value:,}")
    if isinstance(value, float):
        if not math.isfinite(value):
            return _e(str(value))
        if value != 0 and (abs(value) >= 1e6 or abs(value) < 1e-3):
            return _e(f"{value:.4g}")
        return _e(f"{value:,.4f}".rstrip("0").rstrip(".") if abs(value) < 1e3 else f"{value:,.1f}")
    if isinstance(value, list):
        if len(value) > 8 and all(isinstance(v, int | float) for v in value):
            nums = [v for v in value if isinstance(v, int | float)]
            return _e(
                f"{len(value)} values, min {min(nums):.4g}, mean {sum(nums) / len(nums):.4g}, "
                f"max {max(nums):.4g}"
            )
        return ", ".join(_fmt(v) for v in value)
    if isinstance(value, dict):
        return _e(json.dumps(value, sort_keys=True))
    return _e(value)


def _kv_table(d: dict) -> str:
    rows = "".join(f"<tr><th>{_e(k)}</th><td class='num'>{_fmt(v)}</td></tr>" for k, v in d.items())
    return f"<table>{rows}</table>"


def _table(header: list[str], rows: list[list[str]]) -> str:
    """``rows`` cells are already escaped HTML."""
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _page(title: str, nav: list[tuple[str, str]], sections: list[str], directory: Path) -> str:
    links = "".join(f"<a href='#{_e(a)}'>{_e(t)}</a>" for a, t in nav)
    return (
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width,initial-scale=1'>"
        "<link rel='icon' href='data:,'>"
        f"<title>{_e(title)}</title><style>{STYLE}</style></head><body>"
        f"<h1>{_e(title)}</h1>"
        f"<p class='meta'>{_e(directory.resolve())} · written "
        f"{_e(time.strftime('%Y-%m-%d %H:%M:%S %Z'))} from the files in this directory "
        "(rewritten by <code>mjgoals figures</code>, <code>mjgoals video</code> and "
        "<code>mjgoals report</code>).</p>"
        f"<nav>{links}</nav>" + "".join(sections) + "</body></html>\n"
    )


def _section(anchor: str, title: str, body: str) -> str:
    return f"<section id='{_e(anchor)}'><h2>{_e(title)}</h2>{body}</section>"


# ----------------------------------------------------------------------------- claims
def claims_section(directory: Path) -> str | None:
    """The paper-claims table from ``report.json`` (None when there is no report.json)."""
    path = directory / "report.json"
    if not path.exists():
        return None
    data, why = _read_json(path)
    claims = data.get("claims") if isinstance(data, dict) else None
    if why or not isinstance(claims, list):
        return _section("claims", "Paper claims", _note(why or "report.json has no claims list"))
    rows = []
    for c in claims:
        if not isinstance(c, dict):
            continue
        verdict = str(c.get("verdict", ""))
        cls = VERDICT_CLASS.get(verdict, "na")
        rows.append(
            [
                _fmt(c.get("id")),
                _e(c.get("name", "")),
                _e(c.get("paper", "")),
                _e(c.get("statistic", "")),
                _fmt(c.get("value")),
                f"<span class='{cls}'>{_e(verdict)}</span>",
                _e(c.get("detail", "")),
            ]
        )
    n_hold = sum(1 for c in claims if isinstance(c, dict) and c.get("verdict") == "holds")
    head = f"<p>{n_hold} of {len(rows)} claims hold (from report.json).</p>"
    table = _table(["#", "claim", "paper", "statistic", "value", "verdict", "detail"], rows)
    return _section("claims", "Paper claims", head + table)


# ----------------------------------------------------------------------------- figures
class _FigureIndex(HTMLParser):
    """Collects (img src, caption text, [data hrefs]) of each <figure> in figures/index.html."""

    def __init__(self) -> None:
        super().__init__()
        self.figures: list[tuple[str, str, list[str]]] = []
        self._in_fig = self._in_cap = self._in_a = False
        self._src, self._text, self._links = "", [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "figure":
            self._in_fig, self._src, self._text, self._links = True, "", [], []
        elif self._in_fig and tag == "img":
            self._src = a.get("src") or ""
        elif self._in_fig and tag == "figcaption":
            self._in_cap = True
        elif self._in_cap and tag == "a":
            self._in_a = True
            if a.get("href"):
                self._links.append(a["href"])

    def handle_endtag(self, tag):
        if tag == "a":
            self._in_a = False
        elif tag == "figcaption":
            self._in_cap = False
        elif tag == "figure" and self._in_fig:
            self._in_fig = False
            if self._src:
                text = " ".join("".join(self._text).split())
                self.figures.append((self._src, text, self._links))

    def handle_data(self, data):
        if self._in_cap and not self._in_a:
            self._text.append(data)


def _inside(base: Path, rel: str) -> Path | None:
    """``base/rel`` if it is a plain relative path to a file inside ``base``, else None."""
    if not rel or "://" in rel or rel.startswith(("/", "#", "data:")):
        return None
    p = (base / rel).resolve()
    try:
        p.relative_to(base.resolve())
    except ValueError:
        return None
    return p if p.is_file() else None


def figure_entries(fig_dir: Path) -> list[tuple[str, str, list[str]]]:
    """(png name, caption, [data file names]) for every PNG in ``fig_dir``: captions from
    ``index.html`` (written by ``mjgoals figures``) where it has them, in its order; PNGs it does
    not list follow with their names as captions. Data files: the links of the caption, else the
    same stem's .csv/.json."""
    entries: list[tuple[str, str, list[str]]] = []
    seen: set[str] = set()
    index = fig_dir / "index.html"
    if index.is_file():
        parser = _FigureIndex()
        try:
            parser.feed(read_text(index, max_bytes=MAX_JSON_BYTES))
        except Exception:  # a malformed index only loses its captions
            parser.figures = []
        for src, caption, links in parser.figures:
            png = _inside(fig_dir, src)
            if png is None or png.name in seen:
                continue
            data = [lk for lk in links if _inside(fig_dir, lk) is not None]
            entries.append((png.name, caption, data))
            seen.add(png.name)
    for png in sorted(fig_dir.glob("*.png")):
        if png.name in seen:
            continue
        caption = SWEEP_CAPTIONS.get(png.stem, png.stem.replace("_", " "))
        data = [p.name for p in (png.with_suffix(".csv"), png.with_suffix(".json")) if p.is_file()]
        entries.append((png.name, caption, data))
    return entries


def figures_section(directory: Path, command: str) -> str:
    fig_dir = directory / "figures"
    entries = figure_entries(fig_dir) if fig_dir.is_dir() else []
    if not entries:
        return _section(
            "figures", "Figures", _note(f"no figures yet: run `{command}` to draw them")
        )
    parts = [f"<p>{len(entries)} figures from figures/, each with the numbers it plots.</p>"]
    for name, caption, data in entries:
        rel = f"figures/{name}"
        links = " ".join(
            f"<a href='{_href('figures/' + d)}'>{_e(Path(d).suffix[1:] or d)}</a>" for d in data
        )
        parts.append(
            f"<figure><img src='{_href(rel)}' alt='{_e(Path(name).stem)}'>"
            f"<figcaption>{_e(caption)} {('data: ' + links) if links else ''}</figcaption>"
            "</figure>"
        )
    return _section("figures", "Figures", "".join(parts))


# ----------------------------------------------------------------------------- run page
def _summary_section(directory: Path) -> str:
    data, why = _read_json(directory / "summary.json")
    if why or not isinstance(data, dict):
        return _section(
            "summary",
            "Summary",
            _note(
                f"{why or 'summary.json is not an object'}: the run has not finished (or was "
                "interrupted); `mjgoals run --resume DIR` continues it"
            ),
        )
    parts = []
    if data.get("finished") is not True:
        parts.append(_note("summary.json says finished = false: these numbers are partial"))
    comp = data.get("competence")
    scalars = {k: v for k, v in data.items() if k != "competence"}
    parts.append(_kv_table(scalars))
    if isinstance(comp, list) and comp:
        side = int(round(math.sqrt(len(comp))))
        if side * side == len(comp):
            rows = []
            for r in range(side - 1, -1, -1):  # the goal map: goal 0 bottom-left (Fig 4)
                rows.append(
                    [
                        f"<b>{r * side + c}</b> {_fmt(comp[r * side + c])}"
                        if isinstance(comp[r * side + c], int | float)
                        else _e(comp[r * side + c])
                        for c in range(side)
                    ]
                )
            parts.append(
                "<p>Final competence ψ of each goal, on the goal map (goal 0 bottom-left):</p>"
                + _table([f"column {c}" for c in range(side)], rows)
            )
        else:
            parts.append(f"<p>Final competence ψ per goal: {_fmt(comp)}</p>")
    plat, _ = _read_json(directory / "figures" / "plateau.json")
    if isinstance(plat, dict) and "t_learnt" in plat:
        parts.append(
            f"<p>T_learnt (every goal at its competence plateau, figures/plateau.json): "
            f"{_fmt(plat['t_learnt'])}</p>"
        )
    return _section("summary", "Summary", "".join(parts))


def _videos_section(directory: Path) -> str:
    vid = directory / "videos"
    goals = sorted(vid.glob("goal_*.mp4")) if vid.is_dir() else []
    mosaic = vid / "all_goals.mp4"
    if not goals and not mosaic.is_file():
        return _section(
            "videos",
            "Videos",
            _note(f"no videos yet: run `mjgoals video {directory}` to render them"),
        )
    stats, _ = _read_json(vid / "render.json")
    stats = stats if isinstance(stats, dict) else {}
    per_goal = stats.get("goals") if isinstance(stats.get("goals"), dict) else {}
    note = VIDEO_NOTE_3D if stats.get("view") == "3d" else VIDEO_NOTE
    parts = [f"<p>{_e(note)}"]
    if stats.get("target"):
        parts.append(f" Target touch: {_e(stats['target'])}.")
    parts.append("</p>")
    if mosaic.is_file():
        parts.append(
            "<figure class='mosaic'><video src='videos/all_goals.mp4' autoplay muted loop "
            "playsinline controls></video><figcaption>All learnt goals on the goal map (goal 0 "
            "bottom-left, as in Fig 4), on one clock.</figcaption></figure>"
        )
    else:
        parts.append(_note("videos/all_goals.mp4 is missing (rendered only with every goal)"))
    cells = []
    for p in goals:
        key = p.stem.removeprefix("goal_").lstrip("0") or "0"
        info = per_goal.get(key) if isinstance(per_goal.get(key), dict) else {}
        if info:
            what = "matched at step" if info.get("matched") else "no match by step"
            step = info.get("body_steps", info.get("steps"))
            cap = f"goal {key}: {what} {_fmt(step)}"
        else:
            cap = f"goal {key}"
        cells.append(
            f"<figure><video src='{_href('videos/' + p.name)}' controls muted loop playsinline "
            f"preload='metadata'></video><figcaption>{_e(cap)}</figcaption></figure>"
        )
    if cells:
        parts.append(f"<div class='goals'>{''.join(cells)}</div>")
    tl = vid / "timelapse.mp4"
    if tl.is_file():
        parts.append(
            "<figure><video src='videos/timelapse.mp4' controls muted loop playsinline "
            "preload='metadata'></video><figcaption>Time-lapse: the body at match events over "
            "the whole run.</figcaption></figure>"
        )
    return _section("videos", "Videos", "".join(parts))


def _evaluation_section(directory: Path) -> str | None:
    path = directory / "evaluation.csv"
    if not path.is_file():
        return None
    try:
        rows = list(csv.reader(io.StringIO(read_text(path), newline="")))
    except (UserError, csv.Error) as exc:
        return _section("evaluation", "Recall evaluation", _note(f"evaluation.csv: {exc}"))
    if not rows:
        return _section("evaluation", "Recall evaluation", _note("evaluation.csv is empty"))
    body = _table(rows[0], [[_e(c) for c in r] for r in rows[1:]])
    return _section("evaluation", "Recall evaluation (evaluation.csv)", body)


def _config_section(directory: Path) -> str:
    path = directory / "config.toml"
    try:
        text = read_text(path, max_bytes=MAX_JSON_BYTES)
    except UserError as exc:
        return _section("config", "Config", _note(f"config.toml cannot be read ({exc})"))
    return _section("config", "Resolved config (config.toml)", f"<pre>{_e(text)}</pre>")


def run_page(directory: Path) -> str:
    """The HTML of a run directory's report page."""
    sections = [_summary_section(directory)]
    claims = claims_section(directory)
    if claims:
        sections.append(claims)
    sections.append(_videos_section(directory))
    sections.append(figures_section(directory, f"mjgoals figures {directory}"))
    ev = _evaluation_section(directory)
    if ev:
        sections.append(ev)
    sections.append(_config_section(directory))
    nav = [("summary", "summary")]
    nav += [("claims", "claims")] if claims else []
    nav += [("videos", "videos"), ("figures", "figures")]
    nav += [("evaluation", "evaluation")] if ev else []
    nav += [("config", "config")]
    return _page(f"mjgoals run {directory.resolve().name}", nav, sections, directory)


# ----------------------------------------------------------------------------- sweep page
def _aggregate_section(directory: Path) -> str:
    data, why = _read_json(directory / "sweep.json")
    points = data.get("points") if isinstance(data, dict) else None
    if why or not isinstance(points, list):
        return _section(
            "aggregate",
            "Aggregate",
            _note(
                f"{why or 'sweep.json has no points'}: the sweep has not finished an invocation "
                "yet; `mjgoals sweep` with the same options continues it"
            ),
        )
    rows = []
    for p in points:
        if not isinstance(p, dict):
            continue
        t = p.get("time_to_convergence") if isinstance(p.get("time_to_convergence"), dict) else {}
        comp = p.get("final_mean_competence")
        comp = comp if isinstance(comp, dict) else {}
        wall = p.get("wall_seconds") if isinstance(p.get("wall_seconds"), dict) else {}
        tc = (
            "-"
            if not t.get("n")
            else f"{_fmt(t.get('median'))} [{_fmt(t.get('q25'))}, {_fmt(t.get('q75'))}]"
        )
        rows.append(
            [
                _e(p.get("title", p.get("label", ""))),
                _fmt(p.get("runs")),
                _fmt(p.get("finished")),
                _fmt(p.get("failed")),
                f"{_fmt(p.get('converged'))} / {_fmt(p.get('finished'))}",
                tc,
                f"{_fmt(comp.get('mean'))} ± {_fmt(comp.get('std'))}",
                _fmt(wall.get("total")),
            ]
        )
    head = (
        ""
        if data.get("complete") is True
        else _note("not every run has finished: the numbers cover the finished runs")
    )
    table = _table(
        [
            "grid point",
            "runs",
            "finished",
            "failed",
            "converged",
            "time to convergence, median [q25, q75]",
            "final mean ψ (mean ± std)",
            "wall s",
        ],
        rows,
    )
    return _section("aggregate", "Aggregate (sweep.json)", head + table)


def _runs_section(directory: Path, spec: dict) -> str:
    agg, _ = _read_json(directory / "sweep.json")
    records = {}
    if isinstance(agg, dict) and isinstance(agg.get("runs"), list):
        records = {str(r.get("name")): r for r in agg["runs"] if isinstance(r, dict)}
    runs = spec.get("runs") if isinstance(spec.get("runs"), list) else []
    if not runs:
        return _section("runs", "Runs", _note("sweep_spec.json lists no runs"))
    rows = []
    for r in runs:
        if not isinstance(r, dict):
            continue
        name = str(r.get("name", ""))
        rec = records.get(name, {})
        page = directory / "runs" / name / PAGE
        link = (
            f"<a href='{_href(f'runs/{name}/{PAGE}')}'>{_e(name)}</a>"
            if page.is_file()
            else f"{_e(name)} <span class='na'>(no run directory yet)</span>"
        )
        rows.append(
            [
                link,
                _fmt(r.get("point")),
                _fmt(r.get("seed_index")),
                _fmt(r.get("seed")),
                _e(rec.get("status", "-")),
                _fmt(rec.get("converged_timestep")),
                _fmt(rec.get("final_mean_competence")),
            ]
        )
    table = _table(
        [
            "run (its report)",
            "grid point",
            "seed index",
            "seed",
            "status",
            "converged at",
            "final mean ψ",
        ],
        rows,
    )
    return _section("runs", "Runs", table)


def sweep_page(directory: Path, spec: dict) -> str:
    """The HTML of a sweep directory's report page (run pages must be written first)."""
    sections = [_aggregate_section(directory)]
    claims = claims_section(directory)
    if claims:
        sections.append(claims)
    sections.append(figures_section(directory, f"mjgoals figures {directory}"))
    sections.append(_runs_section(directory, spec))
    shown = {k: v for k, v in spec.items() if k != "runs"}
    sections.append(
        _section(
            "spec",
            "Sweep spec (sweep_spec.json, without the run list)",
            f"<pre>{_e(json.dumps(shown, indent=2, sort_keys=True))}</pre>",
        )
    )
    nav = [("aggregate", "aggregate")]
    nav += [("claims", "claims")] if claims else []
    nav += [("figures", "figures"), ("runs", "runs"), ("spec", "spec")]
    return _page(f"mjgoals sweep {directory.resolve().name}", nav, sections, directory)


# ----------------------------------------------------------------------------- entry point
def write_report_page(directory: Path) -> Path:
    """Write ``directory/report.html`` for a run or a sweep directory (for a sweep, also every
    run directory's own page); return its path. Not a run or sweep directory: a UserError."""
    d = Path(directory)
    if not d.is_dir():
        raise UserError(f"not a directory: {d}")
    if (d / "sweep_spec.json").is_file():
        spec, why = _read_json(d / "sweep_spec.json")
        if why or not isinstance(spec, dict):
            raise UserError(f"{d}/sweep_spec.json: {why or 'not an object'}")
        for r in spec.get("runs") or []:
            # a plain name inside runs/, never through a link (docs/rundir.md)
            run_dir = child_dir(d / "runs", r.get("name")) if isinstance(r, dict) else None
            if run_dir is not None and (run_dir / "config.toml").is_file():
                _write(run_dir / PAGE, run_page(run_dir))
        text = sweep_page(d, spec)
    elif (d / "config.toml").is_file():
        text = run_page(d)
    else:
        raise UserError(
            f"{d} is neither a run directory (config.toml) nor a sweep (sweep_spec.json)"
        )
    out = d / PAGE
    _write(out, text)
    return out


def _write(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")), mode="wb")
