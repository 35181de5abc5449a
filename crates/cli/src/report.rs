//! `report.html` of `demospeedup run`: the result table, the plan, the loss curves and the first
//! episodes' entropy plots, all by relative path so the folder can be moved or served as is.

use std::path::Path;

use anyhow::Result;
use demospeedup_data::write_atomic;
use demospeedup_sim::Task;
use serde_json::Value;

use crate::run::PlanFile;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// Writes `<run>/report.html`.
pub fn write(run: &Path, task: &Task, table: &str, metrics: &Value, plan: &PlanFile) -> Result<()> {
    let mut rows = String::new();
    for (name, key) in [("Origin", "origin"), ("DemoSpeedup", "demospeedup")] {
        let m = &metrics[key];
        let ci = &m["success_ci95"];
        rows.push_str(&format!(
            "<tr><td>{name}</td><td>{}</td><td>[{}, {}]</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            num(&m["success_rate"], 2),
            num(&ci[0], 2),
            num(&ci[1], 2),
            num(&m["mean_success_len"], 1),
            num(&m["mean_success_len_official"], 1),
            if key == "origin" { "1.00×".to_string() } else { format!("{}×", num(&metrics["speedup"], 2)) },
        ));
    }
    // Several trainings (`--fast-seeds`): the row above is their pool; each follows.
    for t in metrics["demospeedup_trainings"]
        .as_array()
        .into_iter()
        .flatten()
    {
        let ci = &t["success_ci95"];
        rows.push_str(&format!(
            "<tr><td>&nbsp;&nbsp;training seed {}</td><td>{}</td><td>[{}, {}]</td><td>{}</td><td>–</td><td>{}×</td></tr>\n",
            t["seed"],
            num(&t["success_rate"], 2),
            num(&ci[0], 2),
            num(&ci[1], 2),
            num(&t["mean_success_len"], 1),
            num(&t["speedup"], 2),
        ));
    }
    let mut plots = String::new();
    for (title, file) in [
        ("Proxy training loss", "proxy/plots/loss.png"),
        ("Fast policy training loss", "fast/plots/loss.png"),
    ] {
        if run.join(file).exists() {
            plots.push_str(&format!("<figure><img src=\"{file}\" alt=\"{title}\"><figcaption>{title}</figcaption></figure>\n"));
        }
    }
    let mut entropy = String::new();
    for e in plan.episodes.iter().take(4) {
        let file = format!("label/plots/episode_{}.png", e.episode);
        if run.join(&file).exists() {
            entropy.push_str(&format!(
                "<figure><img src=\"{file}\" alt=\"episode {0}\"><figcaption>Episode {0}: z-scored entropy, precision (green) / casual (red); strip below: ground truth</figcaption></figure>\n",
                e.episode
            ));
        }
    }
    let seconds = metrics["seconds"].as_object().map_or(String::new(), |m| {
        m.iter()
            .map(|(k, v)| format!("{k} {}", num(v, 0)))
            .collect::<Vec<_>>()
            .join(" s · ")
            + " s"
    });
    let html = format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>DemoSpeedup — {task}</title>
<style>
body {{ font-family: sans-serif; max-width: 1040px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; }} td, th {{ border: 1px solid #bbb; padding: 4px 10px; text-align: right; }}
td:first-child, th:first-child {{ text-align: left; }} img {{ max-width: 100%; }} figure {{ margin: 1em 0; }}
pre {{ background: #f5f5f5; padding: 8px; }}
</style></head><body>
<h1>DemoSpeedup on ALOHA {task}</h1>
<table>
<tr><th>policy</th><th>success</th><th>95 % CI (Wilson)</th><th>mean successful length (steps)</th><th>official length (break index)</th><th>speed-up</th></tr>
{rows}</table>
<p>Both policies run at the original 50 Hz with the same step budget; speed-up = Origin's mean successful length / DemoSpeedup's.</p>
<h2>Plan</h2>
<p>r_low {r_low}, r_high {r_high}, proxy K {kp} → fast K {kf}; planned speed-up {sp}× over {frames} frames; precision share {prec} %.</p>
<h2>Segmentation (first episodes)</h2>
{entropy}
<h2>Training</h2>
{plots}
<h2>Table as printed</h2>
<pre>{table}</pre>
<p>Stage times: {seconds}. Everything needed to re-run is in <a href="config.toml">config.toml</a>; numbers in <a href="metrics.json">metrics.json</a>.</p>
</body></html>
"#,
        task = task.name(),
        r_low = plan.r_low,
        r_high = plan.r_high,
        kp = plan.proxy_chunk,
        kf = plan.chunk,
        sp = format_args!("{:.2}", plan.summary.speedup),
        frames = plan.summary.frames,
        prec = format_args!("{:.0}", 100.0 * plan.summary.precision_share),
        table = esc(table),
    );
    write_atomic(&run.join("report.html"), html.as_bytes())?;
    Ok(())
}

/// Writes `<comparison>/report.html`: the pooled table, the Pareto plot and the GIFs of the
/// filmed arms on the same evaluation poses, side by side.
pub fn write_compare(dir: &Path, table_md: &str, gifs: &[(String, Vec<String>)]) -> Result<()> {
    let mut videos = String::new();
    let n = gifs.iter().map(|(_, g)| g.len()).max().unwrap_or(0);
    for i in 0..n {
        videos.push_str(&format!(
            "<h3>Evaluation pose {i}</h3>\n<div class=\"row\">\n"
        ));
        for (arm, files) in gifs {
            if let Some(f) = files.get(i) {
                videos.push_str(&format!(
                    "<figure><img src=\"{f}\" alt=\"{arm}, pose {i}\"><figcaption>{arm}</figcaption></figure>\n"
                ));
            }
        }
        videos.push_str("</div>\n");
    }
    if videos.is_empty() {
        videos = "<p>No videos (run with <code>--videos N</code> and the arms origin, constant-3x, demospeedup).</p>".into();
    }
    let html = format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>DemoSpeedup — comparison</title>
<style>
body {{ font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }}
pre {{ background: #f5f5f5; padding: 8px; white-space: pre-wrap; }} img {{ max-width: 100%; }}
.row {{ display: flex; gap: 12px; }} .row figure {{ margin: 0; }}
</style></head><body>
<h1>DemoSpeedup — the comparison</h1>
<p>Every arm is evaluated on the same poses as Origin; pooled rows pair (seed, pose) with Origin's
<code>last</code> checkpoint. Numbers in <a href="table.json">table.json</a>.</p>
<pre>{table}</pre>
<h2>Success against speed</h2>
<img src="pareto.png" alt="Pareto plot">
<h2>The same poses, side by side (first seed)</h2>
{videos}
</body></html>
"#,
        table = esc(table_md),
    );
    write_atomic(&dir.join("report.html"), html.as_bytes())?;
    Ok(())
}
