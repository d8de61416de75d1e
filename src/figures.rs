//! Figures of a results directory (plotters, PNG and SVG, text in the committed DejaVu Sans):
//! the paper's Fig. 3, win rate against demonstrations per preference, one panel per density.

use crate::inspect::register_fonts;
use crate::report::SummaryRow;
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Panels of Fig. 3, left to right.
const PANELS: [(&str, &str); 4] = [
    ("sparse", "Sparse"),
    ("medium", "Medium"),
    ("dense", "Dense"),
    ("all", "All preferences"),
];

/// Line colours by method, fixed so every figure uses the same.
fn method_color(label: &str) -> RGBColor {
    let base = label.split(' ').next().unwrap_or(label);
    match base {
        "lcrl" => RGBColor(110, 110, 110),
        "explicit-oracle" => RGBColor(230, 140, 30),
        "explicit-llm" => RGBColor(240, 200, 60),
        "masked-oracle" => RGBColor(30, 90, 200),
        "masked-llm" => RGBColor(90, 180, 230),
        _ => {
            let h = label
                .bytes()
                .fold(7u32, |h, b| h.wrapping_mul(31).wrapping_add(b as u32));
            RGBColor(
                (h % 200) as u8,
                ((h / 200) % 200) as u8,
                ((h / 40000) % 200) as u8,
            )
        }
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    phase: &str,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(45);
    let (legend, body) = rest.split_vertically(35);
    top.titled(title, ("sans-serif", 26))?;
    let panels = body.split_evenly((1, PANELS.len()));
    let phase_rows: Vec<&SummaryRow> = rows.iter().filter(|r| r.phase == phase).collect();
    let max_demos = phase_rows.iter().map(|r| r.demos).max().unwrap_or(1).max(2) as f64;
    let lowest = phase_rows
        .iter()
        .map(|r| r.win_rate - r.win_rate_se)
        .filter(|v| v.is_finite())
        .fold(0.3f64, f64::min);
    let y_min = ((lowest - 0.02) * 10.0).floor().max(0.0) / 10.0;
    let mut labels: Vec<String> = phase_rows.iter().map(|r| r.label()).collect();
    labels.sort();
    labels.dedup();
    // One legend row for all panels, under the title.
    let mut x = 70;
    for label in &labels {
        let color = method_color(label);
        legend.draw(&PathElement::new(
            [(x, 17), (x + 30, 17)],
            color.stroke_width(4),
        ))?;
        legend.draw(&Text::new(label.clone(), (x + 38, 8), ("sans-serif", 17)))?;
        x += 38 + 9 * label.len() as i32 + 40;
    }
    if labels.is_empty() {
        legend.draw(&Text::new(
            "no finished runs for this phase".to_string(),
            (70, 8),
            ("sans-serif", 17),
        ))?;
    }
    for (k, (panel, (density, name))) in panels.iter().zip(PANELS).enumerate() {
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(if k == 0 { 60 } else { 40 })
            .build_cartesian_2d((0.8f64..max_demos * 1.25).log_scale(), y_min..1.0f64)?;
        chart
            .configure_mesh()
            .x_desc("demonstrations per preference")
            .y_desc(if k == 0 { "win rate" } else { "" })
            .x_label_formatter(&|v| format!("{v:.0}"))
            .light_line_style(RGBColor(238, 238, 238))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()?;
        for label in &labels {
            let mut points: Vec<&SummaryRow> = phase_rows
                .iter()
                .copied()
                .filter(|r| &r.label() == label && r.density == density)
                .collect();
            if points.is_empty() {
                continue;
            }
            points.sort_by_key(|r| r.demos);
            let color = method_color(label);
            let upper: Vec<(f64, f64)> = points
                .iter()
                .map(|r| (r.demos as f64, r.win_rate + r.win_rate_se))
                .collect();
            let lower: Vec<(f64, f64)> = points
                .iter()
                .rev()
                .map(|r| (r.demos as f64, r.win_rate - r.win_rate_se))
                .collect();
            if points.len() > 1 {
                chart.draw_series(std::iter::once(Polygon::new(
                    upper.into_iter().chain(lower).collect::<Vec<_>>(),
                    color.mix(0.18).filled(),
                )))?;
            } else {
                let r = points[0];
                chart.draw_series(std::iter::once(PathElement::new(
                    [
                        (r.demos as f64, r.win_rate - r.win_rate_se),
                        (r.demos as f64, r.win_rate + r.win_rate_se),
                    ],
                    color.stroke_width(2),
                )))?;
            }
            let line: Vec<(f64, f64)> = points
                .iter()
                .map(|r| (r.demos as f64, r.win_rate))
                .collect();
            chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(3)))?;
            chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, color.filled())))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Writes `stem.png` and `stem.svg`, each through a temporary file and a rename.
fn render(rows: &[SummaryRow], phase: &str, title: &str, stem: &Path) -> Result<()> {
    let size = (1600, 480);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let tmp = |p: &Path, ext: &str| {
        p.with_file_name(format!(
            ".{}.tmp.{ext}",
            p.file_stem().unwrap_or_default().to_string_lossy()
        ))
    };
    let (tmp_png, tmp_svg) = (tmp(&png, "png"), tmp(&svg, "svg"));
    draw(
        &BitMapBackend::new(&tmp_png, size).into_drawing_area(),
        rows,
        phase,
        title,
    )
    .with_context(|| format!("drawing {}", png.display()))?;
    draw(
        &SVGBackend::new(&tmp_svg, size).into_drawing_area(),
        rows,
        phase,
        title,
    )
    .with_context(|| format!("drawing {}", svg.display()))?;
    std::fs::rename(&tmp_png, &png).with_context(|| format!("writing {}", png.display()))?;
    std::fs::rename(&tmp_svg, &svg).with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// The paper's Fig. 3: (a) train preferences after pretraining, (b) test preferences after
/// fine-tuning, into `dir/fig3a-train-pretrain.{png,svg}` and `dir/fig3b-test-finetuned.{png,svg}`.
pub fn fig3(rows: &[SummaryRow], dir: &Path) -> Result<()> {
    register_fonts()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    render(
        rows,
        "pretrain",
        "(a) Win rate on train preferences after pretraining",
        &dir.join("fig3a-train-pretrain"),
    )?;
    render(
        rows,
        "finetuned",
        "(b) Win rate on test preferences after fine-tuning",
        &dir.join("fig3b-test-finetuned"),
    )
}
