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
