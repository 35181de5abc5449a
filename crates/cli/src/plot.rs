//! PNG plots (paper Fig. 6 style): the entropy curve with precision / casual shading.

use std::path::Path;

use anyhow::{anyhow, Context, Result};

/// A plotting error naming the plot's file (the backend's own message names none).
fn drawing<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow!("{}: drawing the plot: {e}", path.display())
}
use demospeedup_core::Phase;
use plotters::prelude::*;
use plotters::style::FontStyle;

const PRECISION: RGBColor = RGBColor(46, 160, 67);
const CASUAL: RGBColor = RGBColor(214, 39, 40);

/// Registers the embedded font once (plots must not depend on the machine's fonts).
fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// Entropy (z-scored, after cleaning) over time, frames shaded green (precision) or red
/// (casual), outliers marked, and ground truth as a strip below where known.
pub fn entropy_plot(
    path: &Path,
    title: &str,
    z_entropy: &[f64],
    labels: &[Phase],
    outliers: &[bool],
    truth: Option<&[Phase]>,
    z_spread: Option<&[f64]>,
) -> Result<()> {
    font();
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1000, 360)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing(path))?;
        let t = z_entropy.len().max(1);
        let (lo, hi) = z_entropy
            .iter()
            .chain(z_spread.unwrap_or_default())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo - 0.3, hi + 0.3)
        } else {
            (-1.0, 1.0)
        };
        let strip = if truth.is_some() {
            0.08 * (hi - lo)
        } else {
            0.0
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..t as f64, (lo - strip)..hi)
            .map_err(drawing(path))?;
        chart
            .configure_mesh()
            .x_desc("frame")
            .y_desc("z-entropy")
            .disable_mesh()
            .draw()
            .map_err(drawing(path))?;
        let shade = |p: Phase| {
            if p == Phase::Precision {
                PRECISION.mix(0.18)
            } else {
                CASUAL.mix(0.12)
            }
        };
        chart
            .draw_series(labels.iter().enumerate().map(|(i, &p)| {
                Rectangle::new([(i as f64, lo), (i as f64 + 1.0, hi)], shade(p).filled())
            }))
            .map_err(drawing(path))?;
        if let Some(tr) = truth {
            chart
                .draw_series(tr.iter().enumerate().map(|(i, &p)| {
                    Rectangle::new(
                        [(i as f64, lo - strip), (i as f64 + 1.0, lo)],
                        if p == Phase::Precision {
                            PRECISION.filled()
                        } else {
                            CASUAL.filled()
                        },
                    )
                }))
                .map_err(drawing(path))?;
        }
        chart
            .draw_series(LineSeries::new(
                z_entropy
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (i as f64 + 0.5, v)),
                BLACK.stroke_width(2),
            ))
            .map_err(drawing(path))?
            .label("entropy (z)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        if let Some(sp) = z_spread {
            let grey = RGBColor(120, 120, 120);
            chart
                .draw_series(LineSeries::new(
                    sp.iter().enumerate().map(|(i, &v)| (i as f64 + 0.5, v)),
                    grey.stroke_width(1),
                ))
                .map_err(drawing(path))?
                .label("sample spread (z)")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey));
        }
        chart
            .draw_series(
                outliers
                    .iter()
                    .enumerate()
                    .filter(|(_, &o)| o)
                    .map(|(i, _)| Cross::new((i as f64 + 0.5, z_entropy[i]), 4, BLUE)),
            )
            .map_err(drawing(path))?
            .label("replaced outlier")
            .legend(|(x, y)| Cross::new((x + 10, y), 4, BLUE));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(drawing(path))?;
        root.present().map_err(drawing(path))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: writing the plot", path.display()))?;
    Ok(())
}

/// Training and validation loss over steps (log scale), one line each.
pub fn loss_plot(path: &Path, title: &str, points: &[(usize, f64, Option<f64>)]) -> Result<()> {
    font();
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (800, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing(path))?;
        let vals = points
            .iter()
            .flat_map(|&(_, t, v)| std::iter::once(t).chain(v))
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo * 0.8, hi * 1.25)
        } else {
            (1e-3, 10.0)
        };
        let x_max = points.last().map_or(1, |p| p.0).max(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0..x_max, (lo..hi).log_scale())
            .map_err(drawing(path))?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("loss (L1 + kl_weight·KL)")
            .y_label_formatter(&|v| {
                let s = format!("{v:.3}");
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            })
            .light_line_style(WHITE)
            .draw()
            .map_err(drawing(path))?;
        let train: Vec<(usize, f64)> = points.iter().map(|&(s, t, _)| (s, t)).collect();
        chart
            .draw_series(LineSeries::new(train, BLUE.stroke_width(2)))
            .map_err(drawing(path))?
            .label("train")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        let val: Vec<(usize, f64)> = points
            .iter()
            .filter_map(|&(s, _, v)| Some((s, v?)))
            .collect();
        if !val.is_empty() {
            chart
                .draw_series(LineSeries::new(val, CASUAL.stroke_width(2)))
                .map_err(drawing(path))?
                .label("validation")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], CASUAL));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(drawing(path))?;
        root.present().map_err(drawing(path))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: writing the plot", path.display()))?;
    Ok(())
}

/// Success against mean successful length, one point per arm (pooled over seeds), with the
/// success rate's 95 % interval as a bar: up-left is better.
pub fn pareto_plot(path: &Path, title: &str, pooled: &[crate::cmd::compare::Pooled]) -> Result<()> {
    font();
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing(path))?;
        let points: Vec<_> = pooled
            .iter()
            .filter(|p| p.checkpoint == "last")
            .filter_map(|p| {
                Some((
                    p.arm.as_str(),
                    p.mean_success_len?,
                    p.success_rate,
                    p.success_ci95,
                ))
            })
            .collect();
        let x_max = points.iter().map(|p| p.1).fold(1.0, f64::max) * 1.15;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..x_max, 0f64..1.05)
            .map_err(drawing(path))?;
        chart
            .configure_mesh()
            .x_desc("mean successful episode length (control steps)")
            .y_desc("success rate (95 % CI)")
            .light_line_style(WHITE)
            .draw()
            .map_err(drawing(path))?;
        for &(arm, len, rate, [lo, hi]) in &points {
            let color = if arm == "demospeedup" {
                PRECISION
            } else if arm.starts_with("origin") {
                BLUE
            } else {
                CASUAL
            };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(len, lo), (len, hi)],
                    color.stroke_width(2),
                )))
                .map_err(drawing(path))?;
            chart
                .draw_series(std::iter::once(Circle::new((len, rate), 5, color.filled())))
                .map_err(drawing(path))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    arm.to_string(),
                    (len + x_max * 0.01, rate + 0.015),
                    ("sans-serif", 15),
                )))
                .map_err(drawing(path))?;
        }
        root.present().map_err(drawing(path))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: writing the plot", path.display()))?;
    Ok(())
}
