"""Render benchmarks/results.json into the pipeline section of docs/benchmarks.md.

Only the text between the pipeline markers is replaced, so other sections of
the page (written by other benchmark scripts) are kept.
"""

import os

START, END = "<!-- pipeline:start -->", "<!-- pipeline:end -->"


def _fmt(x, digits=3):
    return f"{x:.{digits}g}"


def render(res, command):
    m = res["machine"]
    lines = [START, "## Pipeline: stages, end to end, baselines", "",
             f"Command: `{command}`. Machine: {m['cpus']} cores, {m['platform']}, Python {m['python']}, "
             f"C parser built: {m['fast_parser']}. Times are the best of the repeats; ratios compare "
             "runs made in the same invocation.", ""]
    lines += ["| case | MB | read | bin | gradients+criteria | statistics | write | s/frame total |",
              "|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        st = c["stages_s_per_frame"]
        lines.append(f"| {c['case']} | {_fmt(c['MB'])} | " + " | ".join(_fmt(st[k]) for k in
                     ("read", "bin", "gradients+criteria", "statistics", "write")) + f" | {_fmt(sum(st.values()))} |")
    lines += ["", "Seconds per frame for each stage (one process).", "",
              "| case | text MB/s (neqdiag) | pandas C parser MB/s | neqdiag / pandas | .gz read s/frame "
              "| H5MD read s/frame | text / H5MD read time |",
              "|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        mb = c["MB"] / c["frames"]
        ours = mb / c["stages_s_per_frame"]["read"]
        pandas = mb / c["pandas_read_s_per_frame"]
        lines.append(f"| {c['case']} | {_fmt(ours)} | {_fmt(pandas)} | {_fmt(ours / pandas)} | "
                     f"{_fmt(c['read_gz_s_per_frame'])} | {_fmt(c['read_h5md_s_per_frame'])} | "
                     f"{_fmt(c['stages_s_per_frame']['read'] / c['read_h5md_s_per_frame'])} |")
    lines += ["", "End to end = dump -> I_s (three parts) and the three Kn -> PDFs -> netCDF + JSON, in one process "
              "through the public API (imports warmed), against OVITO's `import_file` + `SpatialBinningModifier` "
              "(mean Velocity and Radius on the same grid) over the same frames, also in-process:", "",
              "| case | neqdiag end to end s (text) | neqdiag end to end s (H5MD) | OVITO read+bin s "
              "| OVITO / neqdiag (text) | neqdiag CLI, fresh process s |",
              "|---|---|---|---|---|---|"]
    for c in res["cases"]:
        lines.append(f"| {c['case']} | {_fmt(c['neqdiag_end_to_end_s'])} | {_fmt(c['neqdiag_end_to_end_h5md_s'])} | "
                     f"{_fmt(c['ovito_read_bin_s'])} | {_fmt(c['ovito_read_bin_s'] / c['neqdiag_end_to_end_s'])} | "
                     f"{_fmt(c['neqdiag_cli_fresh_process_s'])} |")
    mem, wk = res["memory"], res["workers"]
    lines += ["", f"Python start-up and imports of a fresh process: {_fmt(res['startup_s'])} s "
              "(included in every end-to-end time).", "",
              "| memory and workers | value |", "|---|---|",
              f"| peak RSS, 1 frame | {_fmt(mem['rss_MiB_1_frame'])} MiB |",
              f"| peak RSS, {res['frames_in_multi_frame_case']} frames | {_fmt(mem['rss_MiB_50_frames'])} MiB "
              f"({_fmt(100 * (mem['rss_MiB_50_frames'] / mem['rss_MiB_1_frame'] - 1), 2)} % more) |",
              f"| {res['frames_in_multi_frame_case']} frames, 1 worker | {_fmt(wk['wall_1_worker'])} s |",
              f"| same, 2 workers | {_fmt(wk['wall_2_workers'])} s (speed-up {_fmt(wk['speedup'])}) |",
              f"| same, OVITO read + bin | {_fmt(res['ovito_50_frames_s'])} s "
              f"(OVITO / neqdiag 2 workers: {_fmt(res['ovito_50_frames_s'] / wk['wall_2_workers'])}) |",
              "", END]
    return "\n".join(lines) + "\n"


def write_report(res, path, command):
    text = open(path).read() if os.path.exists(path) else "# Benchmarks\n\n"
    block = render(res, command)
    if START in text and END in text:
        text = text[: text.index(START)] + block.rstrip("\n") + text[text.index(END) + len(END):]
    else:
        text = text.rstrip("\n") + "\n\n" + block
    with open(path, "w") as fh:
        fh.write(text)
