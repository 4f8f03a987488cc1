"""reports/one_pass.md and reports/figures/one_pass.png from the `one_pass` stage's results."""

from __future__ import annotations

import math
from pathlib import Path


def _f(v, fmt=".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _bin(row) -> str:
    hi = "inf" if math.isinf(row["hi"]) else f"{row['hi']:g}"
    return f"[{row['lo']:g}, {hi})"


def targets(results: dict) -> list[tuple[str, str, bool | None]]:
    """``(target, measured, met)`` of the one-pass detector against the reference."""
    one, ref, want = results["one_pass"], results["reference"], results["targets"]
    out = []
    s = results["single"]
    if one in s and ref in s and s[ref]["loss_common"]:
        ratio = s[one]["loss_common"] / s[ref]["loss_common"]
        out.append(
            (
                f"single-object eq. (1) at most {want['single_ratio']:g}x {ref}'s",
                f"{s[one]['loss_common']:.4f} against {s[ref]['loss_common']:.4f} m ({ratio:.2f}x)",
                ratio <= want["single_ratio"],
            )
        )
    m = results["multi"]
    if one in m:
        gap = want["touching_gap"]
        n, found = _pooled(m[one]["by_gap"], hi=gap)
        rec = found / n if n else None
        ref_n, ref_found = _pooled(m[ref]["by_gap"], hi=gap) if ref in m else (0, 0.0)
        ref_rec = ref_found / n if n and ref_n else None
        out.append(
            (
                f"recall >= {want['touching_recall']:g} with a neighbour closer than {gap:g} m",
                f"{_f(rec)} ({n} objects; {ref}: {_f(ref_rec)})",
                None if rec is None else rec >= want["touching_recall"],
            )
        )
        # the apart target's own scoring where the stage made one, else the tables'
        tables = {"n_scenes": results["n_scenes"], "by_gap": {k: v["by_gap"] for k, v in m.items()}}
        apart = results.get("apart") or tables
        rows = apart["by_gap"]
        out.append(_apart(rows[one], rows.get(ref), ref, want["apart_gap"], apart["n_scenes"]))
    t = results["timing"]
    for suffix, label in (("", "fp32"), (".int8", "int8")):
        a, b = t.get(one + suffix), t.get(ref + suffix)
        if not a:
            continue
        at = {r["objects"]: r for r in a}
        if 1 in at and 10 in at:
            growth = at[10]["detector_ms"] / at[1]["detector_ms"]
            out.append(
                (
                    f"{label}: detector at 10 objects <= {want['growth']:g}x at 1",
                    f"{growth:.2f}x",
                    growth <= want["growth"],
                )
            )
        if b and 10 in at:
            bt = {r["objects"]: r for r in b}
            share = at[10]["detector_ms"] / bt[10]["detector_ms"]
            out.append(
                (
                    f"{label}: detector at 10 objects <= {want['share']:g} of {ref + suffix}'s",
                    f"{at[10]['detector_ms']:.2f} against {bt[10]['detector_ms']:.2f} ms ({share:.2f})",
                    share <= want["share"],
                )
            )
        if suffix == ".int8" and 10 in at:
            rate = at[10]["end_to_end_scans_per_s"]
            out.append(
                (
                    f"int8: end to end >= {want['scans_per_s']:g} scans/s at 10 objects",
                    f"{rate:.0f} scans/s",
                    rate >= want["scans_per_s"],
                )
            )
    return out


def _pooled(by_gap: list, lo: float = 0.0, hi: float = math.inf) -> tuple[int, float]:
    """``(objects, objects found)`` over the gap bins (rows of ``by_gap``) within ``[lo, hi]``."""
    rows = [r for r in by_gap if r["lo"] >= lo and r["hi"] <= hi and r["objects"]]
    return sum(r["objects"] for r in rows), sum(r["recall"] * r["objects"] for r in rows)


def _apart(one: list, ref: list | None, name: str, gap: float, n_scenes: int) -> tuple[str, str, bool | None]:
    """Objects with nothing within ``gap`` m in ``n_scenes`` scenes (``by_gap`` rows of each
    detector): the one-pass detector misses no more of them than the reference (segmentation is
    no handicap there, so the one-pass detector must lose nothing)."""
    n, found = _pooled(one, lo=gap)
    target = f"no loss with nothing closer than {gap:g} m: misses at most {name}'s"
    if not n or ref is None:
        return target, f"{n} objects", None
    lost = round(n - found)
    ref_n, ref_found = _pooled(ref, lo=gap)
    ref_lost = round(ref_n - ref_found)
    return target, f"{lost} of {n:,} missed in {n_scenes:,} scenes ({name}: {ref_lost})", lost <= ref_lost


def markdown(results: dict) -> str:
    one = results["one_pass"]
    lines = [
        "# The one-pass detector beside the per-segment pipeline",
        "",
        f"Measured on {results['machine']} by `dvc repro one_pass` (conf/one_pass/default.yaml). Every "
        "detector runs through `SituationAwareness.detect`: the front end, then segmentation and one "
        f"detection per segment, or the whole level scan at once (`{one}`).",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
    ]
    for name, measured, met in targets(results):
        lines.append(f"| {name} | {measured} | {'-' if met is None else ('yes' if met else 'no')} |")
    lines += [
        "",
        f"## Multi-object test scenes ({results['n_scenes']:,})",
        "",
        f"An object counts when it shows at least {results['min_visible']} returns; a detection finds "
        f"it when its centre lies within the object's major radius (at least {results['gate_min']:g} m), "
        "one to one; a detection paired with a fainter object is left out of the precision.",
        "",
        "| detector | recall | precision | eq. (1) of found objects (m) | objects | ms per scan |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, m in results["multi"].items():
        o = m["overall"]
        lines.append(
            f"| {name} | {_f(o['recall'])} | {_f(o['precision'])} | {_f(o['loss'], '.4f')} | "
            f"{o['objects']:,} | {_f(m['ms_per_scan'], '.2f')} |"
        )
    for key, title in (("by_gap", "gap to the nearest neighbour (m)"), ("by_hidden", "hidden fraction")):
        names = list(results["multi"])
        lines += ["", f"### Recall by {title}", "", f"| {title} | objects | " + " | ".join(names) + " |"]
        lines.append("|---|---:|" + "---:|" * len(names))
        rows = results["multi"][names[0]][key]
        for k, row in enumerate(rows):
            cells = [_f(results["multi"][n][key][k]["recall"]) for n in names]
            lines.append(f"| {_bin(row)} | {row['objects']:,} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"## Single-object test scans ({results['n_single']:,}, the synthetic dataset's)",
        "",
        "| detector | found | eq. (1), scans every detector found (m) | eq. (1), its found scans (m) "
        "| ms per scan |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, s in results["single"].items():
        lines.append(
            f"| {name} | {_f(s['found'])} | {_f(s['loss_common'], '.4f')} | {_f(s['loss_found'], '.4f')} | "
            f"{_f(s['ms_per_scan'], '.2f')} |"
        )
    if results["timing"]:
        objects = [r["objects"] for r in next(iter(results["timing"].values()))]
        lines += [
            "",
            "## Time per scan (`ellipsemap bench` scenes, hovering LIDAR)",
            "",
            "Detector: the net and, for the one-pass model, the grouping of its votes, ms of the "
            "median scan (mean in parentheses); end to end: `process` + `map`, scans/s over all. "
            f"Models and scenes take turns, {results.get('timing_block', '?')} scans at a time, "
            f"{results.get('timing_scans', '?')} scans each.",
            "",
            "| model | "
            + " | ".join(f"detector ms, {n} obj." for n in objects)
            + " | end to end scans/s, "
            + ", ".join(str(n) for n in objects)
            + " obj. |",
            "|---|" + "---:|" * (len(objects) + 1),
        ]
        for name, rows in results["timing"].items():
            cells = [
                _f(r["detector_ms"], ".2f")
                + (f" ({r['detector_ms_mean']:.2f})" if "detector_ms_mean" in r else "")
                for r in rows
            ]
            rates = ", ".join(f"{r['end_to_end_scans_per_s']:.0f}" for r in rows)
            lines.append(f"| {name} | " + " | ".join(cells) + f" | {rates} |")
    return "\n".join(lines) + "\n"


def figure(path, results: dict) -> Path:
    """Recall by gap and by hidden fraction per detector, and detector time against objects."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, key, title in (
        (axes[0], "by_gap", "recall by gap to the nearest neighbour (m)"),
        (axes[1], "by_hidden", "recall by hidden fraction"),
    ):
        for name, m in results["multi"].items():
            rows = m[key]
            ax.plot(
                range(len(rows)),
                [r["recall"] if r["recall"] is not None else float("nan") for r in rows],
                marker="o",
                label=name,
            )
            ax.set_xticks(range(len(rows)), [_bin(r) for r in rows], rotation=30, fontsize=8)
        ax.set_title(title)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    for name, rows in results["timing"].items():
        axes[2].plot([r["objects"] for r in rows], [r["detector_ms"] for r in rows], marker="o", label=name)
    axes[2].set_xlabel("objects in view")
    axes[2].set_ylabel("detector ms per scan")
    axes[2].set_title(f"time per scan ({results['machine']})", fontsize=9)
    axes[2].grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
