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
    threads = res.get("workers", {}).get("threads", 2)
    lines = [START, "## Pipeline: stages, end to end, baselines", "",
             f"Command: `{command}`. Machine: {m['cpus']} cores, {m['platform']}, Python {m['python']}, "
             f"C parser built: {m['fast_parser']}. Times are the best of the repeats (of at least 7 for the reads "
             "the text / pandas and H5MD / text ratios compare, both sides alike: single reads of 15-80 ms; the "
             "H5MD / text ratios from the two reads alternated); "
             "ratios compare runs made in the same invocation.", ""]
    stages = ("read", "bin", "precision floor", "gradients", "criteria", "noise floors", "statistics", "write")
    lines += ["| case | MB | " + " | ".join(stages) + " | s/frame total |", "|---" * (len(stages) + 3) + "|"]
    for c in res["cases"]:
        st = c["stages_s_per_frame"]
        lines.append(f"| {c['case']} | {_fmt(c['MB'])} | " + " | ".join(_fmt(st[k]) if k in st else "-" for k in
                     stages) + f" | {_fmt(sum(st.values()))} |")
    lines += ["", "Seconds per frame for each stage (one process): precision floor = theta's floor from the "
              "printed velocity digits per cell; gradients = those of eps_s, theta and u that the four criteria "
              "need; criteria = g0, I_s with its parts, the three Kn and their flags, given the gradients; "
              "noise floors = the equilibrium-noise level of every criterion "
              "(both part of every analysis). Reading (here and below) streams the frames, each dropped "
              "before the next is read, as the pipeline does and as the pandas baseline drops each table.", "",
              "The text reader parses with one thread by default, as pandas' parser does; "
              f"`--threads {threads}` (`neqdiag.threads`) parses a large frame in {threads} ranges at once.", "",
              "| case | text MB/s (one thread, the default) | pandas C parser MB/s | neqdiag / pandas (one core) "
              f"| text MB/s, --threads {threads} | .gz read s/frame "
              f"| H5MD read s/frame | text / H5MD read time (one thread; --threads {threads}) |",
              "|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        mb = c["MB"] / c["frames"]
        one = c["stages_s_per_frame"]["read"]
        auto = c.get("read_threads_s_per_frame", float("nan"))
        pandas = mb / c["pandas_read_s_per_frame"]
        h5 = c["read_h5md_s_per_frame"]
        beside = c.get("read_text_beside_h5md_s_per_frame", one)  # text read alternated with the H5MD read
        lines.append(f"| {c['case']} | {_fmt(mb / one)} | {_fmt(pandas)} | {_fmt(mb / one / pandas)} | "
                     f"{_fmt(mb / auto)} | {_fmt(c['read_gz_s_per_frame'])} | {_fmt(h5)} | "
                     f"{_fmt(beside / h5)}, {_fmt(auto / h5)} |")
    lines += ["", "End to end = dump -> I_s (three parts) and the three Kn -> PDFs -> netCDF + JSON, in one process "
              "through the public API (imports warmed), against OVITO's `import_file` + `SpatialBinningModifier` "
              "(mean Velocity and Radius on the same grid) over the same frames, also in-process:", "",
              f"| case | frames | neqdiag end to end s (text) | same, --threads {threads} "
              "| same, `--read-ahead` "
              "| neqdiag end to end s (H5MD) | OVITO read+bin s "
              f"| OVITO / neqdiag (text; --threads {threads}) | neqdiag, 2 workers s | OVITO / neqdiag 2 workers "
              "| neqdiag CLI, fresh process s |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        w2 = c.get("neqdiag_end_to_end_2_workers_s")
        one = c.get("neqdiag_end_to_end_threads_s", float("nan"))
        lines.append(f"| {c['case']} | {c['frames']} | {_fmt(c['neqdiag_end_to_end_s'])} | {_fmt(one)} | "
                     f"{_fmt(c.get('neqdiag_end_to_end_read_ahead_s', float('nan')))} | "
                     f"{_fmt(c['neqdiag_end_to_end_h5md_s'])} | "
                     f"{_fmt(c['ovito_read_bin_s'])} | {_fmt(c['ovito_read_bin_s'] / c['neqdiag_end_to_end_s'])}; "
                     f"{_fmt(c['ovito_read_bin_s'] / one)} | "
                     + (f"{_fmt(w2)} | {_fmt(c['ovito_read_bin_s'] / w2)} | " if w2 else "- | - | ")
                     + f"{_fmt(c['neqdiag_cli_fresh_process_s'])} |")
    mem, wk = res["memory"], res["workers"]
    lines += ["", f"Python start-up and imports of a fresh process: {_fmt(res['startup_s'])} s "
              "(included in the fresh-process CLI times only; the in-process end-to-end times start with imports warmed).", "",
              "| memory and workers | value |", "|---|---|",
              f"| peak RSS, 1 frame | {_fmt(mem['rss_MiB_1_frame'])} MiB |",
              f"| peak RSS, {res['frames_in_multi_frame_case']} frames | {_fmt(mem['rss_MiB_50_frames'])} MiB "
              f"({_fmt(100 * (mem['rss_MiB_50_frames'] / mem['rss_MiB_1_frame'] - 1), 2)} % more) |",
              f"| peak RSS with `--read-ahead`, 1 / {res['frames_in_multi_frame_case']} frames | "
              f"{_fmt(mem['rss_MiB_1_frame_read_ahead'])} / {_fmt(mem['rss_MiB_50_frames_read_ahead'])} MiB "
              f"({_fmt(100 * (mem['rss_MiB_50_frames_read_ahead'] / mem['rss_MiB_1_frame_read_ahead'] - 1), 2)}"
              " % more) |",
              f"| {res['frames_in_multi_frame_case']} frames, 1 process (the default: one thread) | "
              f"{_fmt(wk['wall_1_worker'])} s |"]
    if "wall_1_process_threads" in wk:
        lines.append(f"| same, 1 process, `--threads {wk['threads']}` | {_fmt(wk['wall_1_process_threads'])} s |")
    lines += [f"| same, 1 process with `--read-ahead` (a second thread) | {_fmt(wk['wall_1_process_read_ahead'])} s |",
              f"| same, `--workers 2` (the parent and one worker process) | {_fmt(wk['wall_2_workers'])} s "
              f"(speed-up {_fmt(wk['speedup'])} over one "
              f"process with one thread"
              + (f", {_fmt(wk['speedup_vs_threads'])} over one with `--threads {wk['threads']}`"
                 if "speedup_vs_threads" in wk else "")
              + f", {_fmt(wk['speedup_vs_read_ahead'])} over `--read-ahead`) |"]
    if "wall_2_workers_parent_only_writes" in wk:
        t = wk["wall_2_workers_parent_only_writes"]
        lines.append(f"| same, 2 worker processes beside a parent that only writes (the design before the parent "
                     f"took a share) | {_fmt(t)} s (speed-up {_fmt(wk['wall_1_worker'] / t)}) |")
    lines += [f"| same, OVITO read + bin | {_fmt(res['ovito_50_frames_s'])} s (OVITO / neqdiag: "
              f"{_fmt(res['ovito_50_frames_s'] / wk['wall_1_worker'])} one process, one thread, "
              + (f"{_fmt(res['ovito_50_frames_s'] / wk['wall_1_process_threads'])} `--threads {wk['threads']}`, "
                 if "wall_1_process_threads" in wk else "")
              + f"{_fmt(res['ovito_50_frames_s'] / wk['wall_1_process_read_ahead'])} `--read-ahead`, "
              f"{_fmt(res['ovito_50_frames_s'] / wk['wall_2_workers'])} 2 workers) |"]
    if "cpu_1_worker_s" in wk:
        default = (f" / {_fmt(wk['cpu_1_process_threads_s'])} s" if "cpu_1_process_threads_s" in wk else "")
        lines.append(f"| CPU time: 1 process{' / `--threads ' + str(wk['threads']) + '`' if default else ''} / `--read-ahead` "
                     f"/ 2 workers (parent + workers) | {_fmt(wk['cpu_1_worker_s'])} s{default} / "
                     f"{_fmt(wk['cpu_1_process_read_ahead_s'])} s / "
                     f"{_fmt(wk['cpu_2_workers_parent_s'])} + {_fmt(wk['cpu_2_workers_workers_s'])} s |")
    if "read_50_frames_s" in res:
        r50 = res["read_50_frames_s"]
        lines.append(f"| reading the {res['frames_in_multi_frame_case']} frames, text / H5MD (streamed) | "
                     f"{_fmt(r50['text'])} s / {_fmt(r50['h5md'])} s ({_fmt(r50['text'] / r50['h5md'])}x)"
                     + (f"; text with `--threads {threads}` {_fmt(r50['text_threads'])} s "
                        f"({_fmt(r50['text_threads'] / r50['h5md'])}x)" if "text_threads" in r50 else "")
                     + " |")
    if "gz_50_frames_s" in res:
        gz = res["gz_50_frames_s"]
        lines.append(f"| the same {res['frames_in_multi_frame_case']} frames gzipped ({_fmt(gz['MB'])} MB), "
                     f"1 process / `--workers 2` | {_fmt(gz['1_process'])} s / {_fmt(gz['2_workers'])} s "
                     "(a compressed file is one task, read in one pass) |")
    lines.append("")
    lines += _targets(res) + ["", END]
    return "\n".join(lines) + "\n"


def _targets(res):
    """Issue 6's targets against this run's numbers: the worst case decides."""
    cases = res["cases"]
    wk = res["workers"]
    threads = wk.get("threads", 2)
    ovito = [c["ovito_read_bin_s"] / c["neqdiag_end_to_end_s"] for c in cases]
    ovito_t = [c["ovito_read_bin_s"] / c["neqdiag_end_to_end_threads_s"] for c in cases
               if "neqdiag_end_to_end_threads_s" in c]
    ovito2 = [c["ovito_read_bin_s"] / c["neqdiag_end_to_end_2_workers_s"] for c in cases
              if c.get("neqdiag_end_to_end_2_workers_s")]
    one = [c["stages_s_per_frame"]["read"] for c in cases]
    pandas = [c["pandas_read_s_per_frame"] / r for c, r in zip(cases, one)]
    h5 = [c.get("read_text_beside_h5md_s_per_frame", r) / c["read_h5md_s_per_frame"] for c, r in zip(cases, one)]
    h5t = [c["read_threads_s_per_frame"] / c["read_h5md_s_per_frame"] for c in cases if "read_threads_s_per_frame" in c]
    m = res["memory"]
    mem = m["rss_MiB_50_frames"] / m["rss_MiB_1_frame"]

    def row(name, goal, values, ok):
        lo, hi = min(values), max(values)
        span = _fmt(lo) if lo == hi else f"{_fmt(lo)} to {_fmt(hi)}"
        return f"| {name} | {goal} | {span} | {'met' if ok(lo) else 'not met'} |"

    out = ["Targets of issue 6 in this run (the worst case decides):", "",
           "| target | goal | measured | |", "|---|---|---|---|",
           row("end to end vs OVITO read + bin, one process (the default)", ">= 2", ovito, lambda v: v >= 2)]
    if ovito_t:
        out.append(row(f"end to end vs OVITO read + bin, one process, `--threads {threads}`", ">= 2", ovito_t,
                       lambda v: v >= 2))
    ovito_ra = [c["ovito_read_bin_s"] / c["neqdiag_end_to_end_read_ahead_s"] for c in cases
                if c.get("neqdiag_end_to_end_read_ahead_s")]
    if ovito_ra:
        out.append(row("end to end vs OVITO read + bin, one process, `--read-ahead`", ">= 2", ovito_ra,
                       lambda v: v >= 2))
    if ovito2:
        out.append(row("end to end vs OVITO read + bin, 2 workers (5-frame files)", ">= 2", ovito2, lambda v: v >= 2))
    if "ovito_50_frames_s" in res:
        n = res["frames_in_multi_frame_case"]
        out.append(row(f"end to end vs OVITO read + bin, one process ({n}-frame file)", ">= 2",
                       [res["ovito_50_frames_s"] / wk["wall_1_worker"]], lambda v: v >= 2))
        if "wall_1_process_threads" in wk:
            out.append(row(f"end to end vs OVITO read + bin, one process, `--threads {threads}` ({n}-frame file)",
                           ">= 2", [res["ovito_50_frames_s"] / wk["wall_1_process_threads"]], lambda v: v >= 2))
        if "wall_1_process_read_ahead" in wk:
            out.append(row(f"end to end vs OVITO read + bin, one process, `--read-ahead` ({n}-frame file)", ">= 2",
                           [res["ovito_50_frames_s"] / wk["wall_1_process_read_ahead"]], lambda v: v >= 2))
        out.append(row(f"end to end vs OVITO read + bin, 2 workers ({n}-frame file)", ">= 2",
                       [res["ovito_50_frames_s"] / wk["wall_2_workers"]], lambda v: v >= 2))
    out += [row("text ingest vs pandas C parser, one core (time ratio)", ">= 1", pandas, lambda v: v >= 1),
            row("H5MD ingest vs text (time ratio)", ">= 5", h5, lambda v: v >= 5)]
    if h5t:
        out.append(row(f"H5MD ingest vs text with `--threads {threads}` (time ratio)", ">= 5", h5t, lambda v: v >= 5))
    if "read_50_frames_s" in res:
        r50 = res["read_50_frames_s"]
        out.append(row(f"H5MD ingest vs text, {res['frames_in_multi_frame_case']}-frame file", ">= 5",
                       [r50["text"] / r50["h5md"]], lambda v: v >= 5))
        if "text_threads" in r50:
            out.append(row(f"H5MD ingest vs text with `--threads {threads}`, {res['frames_in_multi_frame_case']}-frame "
                           "file", ">= 5", [r50["text_threads"] / r50["h5md"]], lambda v: v >= 5))
    out += [row("peak RSS 50 frames / 1 frame", "<= 1.10", [mem], lambda v: v <= 1.10),
            row("2 workers vs 1 process on 50 frames", ">= 1.7", [wk["speedup"]], lambda v: v >= 1.7)]
    if "speedup_vs_threads" in wk:
        out.append(row(f"2 workers vs 1 process with `--threads {threads}` on 50 frames", ">= 1.7",
                       [wk["speedup_vs_threads"]], lambda v: v >= 1.7))
    return out


def write_report(res, path, command):
    text = open(path).read() if os.path.exists(path) else "# Benchmarks\n\n"
    block = render(res, command)
    if START in text and END in text:
        text = text[: text.index(START)] + block.rstrip("\n") + text[text.index(END) + len(END):]
    else:
        text = text.rstrip("\n") + "\n\n" + block
    with open(path, "w") as fh:
        fh.write(text)
