"""The paper's published peak errors (docs/paper_notes.md §5) and a side-by-side comparison."""
from __future__ import annotations

from importlib import resources

from quav_config import load_toml


def paper_results() -> dict:
    return load_toml(resources.files("gcs_tools.data").joinpath("paper_results.toml"))


def compare(summary: dict) -> list[tuple[str, float, float, float]]:
    """(quantity, ours, paper, ours/paper) for every published peak of the summary's scenario."""
    paper = paper_results().get(summary.get("scenario", ""))
    if paper is None:
        return []
    rows = []
    axes = {"pos": "xyz", "att": ("roll", "pitch", "yaw")}
    for key, ours, label in (("pos", summary["peak"]["pos"], "pos"), ("att", summary["peak"]["att"], "att"),
                             ("after_2s_pos", summary["after_2s_peak"]["pos"], "pos after 2 s"),
                             ("after_2s_att", summary["after_2s_peak"]["att"], "att after 2 s")):
        names = axes["pos" if "pos" in key else "att"]
        for i, name in enumerate(names):
            rows.append((f"{label} {name}", ours[i], paper[key][i], ours[i] / paper[key][i]))
    if "vel_z" in paper:
        rows.append(("vel z", summary["peak"]["vel"][2], paper["vel_z"], summary["peak"]["vel"][2] / paper["vel_z"]))
    return rows


def markdown_table(as_sim: dict[str, dict], table: dict[str, dict] | None = None) -> str:
    """Paper vs ours (as-simulated inertia) per scenario, plus ours with table inertia if given."""
    paper = paper_results()
    f = lambda v: " ".join(f"{x:.2e}" for x in v)  # noqa: E731
    lines = ["| scenario | source | peak pos x y z [m] | peak att roll pitch yaw [rad] | after 2 s pos [m] | "
             "after 2 s att [rad] | worst ours/paper |",
             "|---|---|---|---|---|---|---|"]
    for name in sorted(as_sim):
        p, s = paper.get(name), as_sim[name]
        if p:
            lines.append(f"| {name} | paper | {f(p['pos'])} | {f(p['att'])} | {f(p['after_2s_pos'])} | "
                         f"{f(p['after_2s_att'])} | |")
        worst = max((r[3] for r in compare(s)), default=float("nan"))
        lines.append(f"| {name} | ours | {f(s['peak']['pos'])} | {f(s['peak']['att'])} | "
                     f"{f(s['after_2s_peak']['pos'])} | {f(s['after_2s_peak']['att'])} | {worst:.3f} |")
        if table and name in table:
            t = table[name]
            lines.append(f"| {name} | ours, table inertia | {f(t['peak']['pos'])} | {f(t['peak']['att'])} | "
                         f"{f(t['after_2s_peak']['pos'])} | {f(t['after_2s_peak']['att'])} | |")
    return "\n".join(lines)
