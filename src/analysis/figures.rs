//! Figures of a results directory (plotters, PNG and SVG, text in the committed DejaVu Sans):
//! the paper's Fig. 3 (win rate per reward density, methods side by side), the demonstration
//! curves (win rate against demonstrations per preference, log axis), Figs. 4 and 5, and the
//! mask-noise figure. Methods carry the paper's names and fixed colours.

use crate::analysis::curves::MeanCurve;
use crate::analysis::inspect::register_fonts;
use crate::analysis::reliability::{MethodRuns, profile};
use crate::records::{DisplayNames, method_rank, phase_description};
use crate::records::{SummaryRow, display_names};
use anyhow::{Context, Result};
use mirl_learn::method::MethodId;
use mirl_learn::phase::{EvalPhase, TrainingPhase};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// Panels of Fig. 3, left to right.
const PANELS: [(&str, &str); 4] = [
    ("sparse", "Sparse"),
    ("medium", "Medium"),
    ("dense", "Dense"),
    ("all", "All preferences"),
];

/// Line and bar colours by method (the registry's), fixed so every figure uses the same; an
/// unregistered name gets a colour of its own from its spelling.
fn method_color(method: &str) -> RGBColor {
    match MethodId::parse(method) {
        Ok(m) => {
            let (r, g, b) = m.info().color;
            RGBColor(r, g, b)
        }
        Err(_) => {
            let h = method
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

/// One line or bar series of a figure: the label that identifies its rows, the name its legend
/// shows and its colour.
struct Series {
    key: String,
    name: String,
    color: RGBColor,
}

/// The series of `rows` (one per distinct `key`), in the paper's method order.
fn series<'a>(
    rows: impl IntoIterator<Item = &'a SummaryRow>,
    key: impl Fn(&SummaryRow) -> String,
    name: impl Fn(&SummaryRow) -> String,
) -> Vec<Series> {
    let mut out: Vec<(usize, Series)> = Vec::new();
    for r in rows {
        let k = key(r);
        if out.iter().any(|(_, s)| s.key == k) {
            continue;
        }
        out.push((
            method_rank(&r.method),
            Series {
                key: k,
                name: name(r),
                color: method_color(&r.method),
            },
        ));
    }
    out.sort_by(|a, b| (a.0, &a.1.key).cmp(&(b.0, &b.1.key)));
    out.into_iter().map(|(_, s)| s).collect()
}

/// The series of whole methods: one per label (lambda, mask noise, instructions), named as the
/// paper does.
fn method_series<'a>(
    rows: impl IntoIterator<Item = &'a SummaryRow>,
    names: &DisplayNames,
) -> Vec<Series> {
    series(rows, |r| r.label(), |r| r.display(names))
}

/// The legend entries of `series`.
fn entries(series: &[Series]) -> Vec<(String, RGBColor)> {
    series.iter().map(|s| (s.name.clone(), s.color)).collect()
}

/// A white figure with `title` on top: returns the legend row and the body below it.
type Areas<DB> = (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>);
fn frame<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str) -> Result<Areas<DB>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(45);
    top.titled(title, ("sans-serif", 26))?;
    Ok(rest.split_vertically(35))
}

/// One legend row: a line in each entry's colour and its label, left to right.
fn draw_legend<DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut x = 70;
    for (label, color) in entries {
        legend.draw(&PathElement::new(
            [(x, 17), (x + 30, 17)],
            color.stroke_width(4),
        ))?;
        legend.draw(&Text::new(label.clone(), (x + 38, 8), ("sans-serif", 17)))?;
        x += 38 + 9 * label.chars().count() as i32 + 40;
    }
    Ok(())
}

/// The demonstration axis: log scale over the measured counts, ticks and grid lines at exactly
/// those counts (no minor grid).
type DemoAxis =
    plotters::coord::combinators::WithKeyPoints<plotters::coord::combinators::LogCoord<f64>>;

fn demo_axis(counts: &[usize]) -> DemoAxis {
    let lo = counts.first().copied().unwrap_or(1).max(1) as f64;
    let hi = counts.last().copied().unwrap_or(2).max(2) as f64;
    (lo / 1.25..hi * 1.25)
        .log_scale()
        .with_key_points(counts.iter().map(|c| *c as f64).collect())
}

/// The demonstration counts of `rows`, ascending.
fn counts<'a>(rows: impl IntoIterator<Item = &'a SummaryRow>) -> Vec<usize> {
    let mut c: Vec<usize> = rows.into_iter().map(|r| r.demos).collect();
    c.sort_unstable();
    c.dedup();
    c
}

/// The lower end of a win-rate axis that shows every `value - se` of `rows`.
fn win_rate_floor<'a>(rows: impl IntoIterator<Item = &'a SummaryRow>, at_most: f64) -> f64 {
    let lowest = rows
        .into_iter()
        .map(|r| r.win_rate - r.win_rate_se)
        .filter(|v| v.is_finite())
        .fold(at_most, f64::min);
    ((lowest - 0.02) * 10.0).floor().max(0.0) / 10.0
}

/// One chart of win rate against demonstrations: a line per series with a shaded standard-error
/// band (a whisker where a series has one count).
fn demo_chart<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    caption: &str,
    rows: &[&SummaryRow],
    lines: &[Series],
    axis: &[usize],
    y_min: f64,
    y_desc: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(panel)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(if y_desc.is_empty() { 40 } else { 60 })
        .build_cartesian_2d(demo_axis(axis), y_min..1.0f64)?;
    chart
        .configure_mesh()
        .x_desc("demonstrations per preference")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_max_light_lines(1)
        .light_line_style(RGBColor(238, 238, 238))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;
    for line in lines {
        let mut points: Vec<&SummaryRow> = rows
            .iter()
            .copied()
            .filter(|r| r.label() == line.key)
            .collect();
        if points.is_empty() {
            continue;
        }
        points.sort_by_key(|r| r.demos);
        let color = line.color;
        let at = |r: &SummaryRow, y: f64| (r.demos as f64, y);
        if points.len() > 1 {
            let band: Vec<(f64, f64)> = points
                .iter()
                .map(|r| at(r, r.win_rate + r.win_rate_se))
                .chain(
                    points
                        .iter()
                        .rev()
                        .map(|r| at(r, r.win_rate - r.win_rate_se)),
                )
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(
                band,
                color.mix(0.18).filled(),
            )))?;
        } else {
            let r = points[0];
            chart.draw_series(std::iter::once(PathElement::new(
                [
                    at(r, r.win_rate - r.win_rate_se),
                    at(r, r.win_rate + r.win_rate_se),
                ],
                color.stroke_width(2),
            )))?;
        }
        let line: Vec<(f64, f64)> = points.iter().map(|r| at(r, r.win_rate)).collect();
        chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(3)))?;
        chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, color.filled())))?;
    }
    Ok(())
}

/// Writes "no finished runs" into an empty legend row.
fn no_runs<DB: DrawingBackend>(legend: &DrawingArea<DB, Shift>, what: &str) -> Result<()>
where
    DB::ErrorType: 'static,
{
    legend.draw(&Text::new(
        format!("no finished runs {what}"),
        (70, 8),
        ("sans-serif", 17),
    ))?;
    Ok(())
}

/// Win rate against demonstrations in one phase, a panel per density and one for all
/// preferences.
fn draw_demos_by_density<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    phase: EvalPhase,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(root, title)?;
    let names = display_names(rows);
    let phase_rows: Vec<&SummaryRow> = rows.iter().filter(|r| r.phase == phase).collect();
    let y_min = win_rate_floor(phase_rows.iter().copied(), 0.3);
    let lines = method_series(phase_rows.iter().copied(), &names);
    draw_legend(&legend, &entries(&lines))?;
    if lines.is_empty() {
        no_runs(&legend, "for this phase")?;
    }
    let axis = counts(phase_rows.iter().copied());
    for (k, (panel, (density, name))) in body
        .split_evenly((1, PANELS.len()))
        .iter()
        .zip(PANELS)
        .enumerate()
    {
        let these: Vec<&SummaryRow> = phase_rows
            .iter()
            .copied()
            .filter(|r| r.density == density)
            .collect();
        let y_desc = if k == 0 { "win rate" } else { "" };
        demo_chart(panel, name, &these, &lines, &axis, y_min, y_desc)?;
    }
    root.present()?;
    Ok(())
}

/// Win rate on all preferences against demonstrations: train after pretraining, test zero-shot,
/// test after fine-tuning (the phases present), the curve sample efficiency is read from.
fn draw_demos_by_phase<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(
        root,
        "Win rate against demonstrations per preference (all preferences; mean ± standard error over seeds)",
    )?;
    let names = display_names(rows);
    let all: Vec<&SummaryRow> = rows.iter().filter(|r| r.density == "all").collect();
    let phases: Vec<EvalPhase> = EvalPhase::PROTOCOL
        .into_iter()
        .filter(|p| all.iter().any(|r| r.phase == *p))
        .collect();
    let lines = method_series(all.iter().copied(), &names);
    draw_legend(&legend, &entries(&lines))?;
    if lines.is_empty() {
        no_runs(&legend, "")?;
    }
    let y_min = win_rate_floor(all.iter().copied(), 0.4);
    let axis = counts(all.iter().copied());
    for (k, (panel, phase)) in body
        .split_evenly((1, phases.len().max(1)))
        .iter()
        .zip(&phases)
        .enumerate()
    {
        let these: Vec<&SummaryRow> = all.iter().copied().filter(|r| r.phase == *phase).collect();
        let caption = phase_description(*phase);
        let caption = caption[..1].to_uppercase() + &caption[1..];
        let y_desc = if k == 0 { "win rate" } else { "" };
        demo_chart(panel, &caption, &these, &lines, &axis, y_min, y_desc)?;
    }
    root.present()?;
    Ok(())
}

/// Densities of the paper's Fig. 3, left to right.
const FIG3_DENSITIES: [(&str, &str); 3] = [
    ("sparse", "Sparse"),
    ("medium", "Medium"),
    ("dense", "Dense"),
];

/// The paper's Fig. 3 panel: win rate per reward density at one demonstration count, a bar per
/// method (mean over seeds, standard-error whiskers, the value on top).
fn draw_fig3<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    phase: EvalPhase,
    title: &str,
    demos: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(
        root,
        &format!("{title}, {demos} demonstrations per preference"),
    )?;
    let names = display_names(rows);
    let these: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.phase == phase && r.demos == demos && r.density != "all")
        .collect();
    let bars = method_series(these.iter().copied(), &names);
    let mut legend_entries = entries(&bars);
    legend_entries.push(("whiskers: standard error over seeds".into(), BLACK));
    draw_legend(&legend, &legend_entries)?;
    if bars.is_empty() {
        no_runs(&legend, "for this phase")?;
    }
    let y_min = win_rate_floor(these.iter().copied(), 0.4) - 0.05;
    let y_min = y_min.max(0.0);
    let groups = FIG3_DENSITIES.len() as f64;
    let mut chart = ChartBuilder::on(&body)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..groups, y_min..1.0f64)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc("win rate")
        .y_max_light_lines(1)
        .light_line_style(RGBColor(238, 238, 238))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;
    chance_line(&mut chart, groups)?;
    let width = 0.8 / bars.len().max(1) as f64;
    for (g, (density, name)) in FIG3_DENSITIES.iter().enumerate() {
        for (b, bar) in bars.iter().enumerate() {
            let Some(r) = these
                .iter()
                .find(|r| r.density == *density && r.label() == bar.key)
            else {
                continue;
            };
            let x0 = g as f64 + 0.1 + b as f64 * width;
            let x1 = x0 + width * 0.9;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, y_min), (x1, r.win_rate)],
                bar.color.filled(),
            )))?;
            let xm = (x0 + x1) / 2.0;
            let (lo, hi) = (r.win_rate - r.win_rate_se, r.win_rate + r.win_rate_se);
            whisker(&mut chart, xm, (lo, hi), Some(width * 0.15))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("{:.3}", r.win_rate),
                (x0, hi + 0.03),
                ("sans-serif", 13),
            )))?;
        }
        // The density's name under its group of bars, in pixels below the plotting area.
        let (px, py) = chart.backend_coord(&(g as f64 + 0.5, y_min));
        let (ox, oy) = root.get_base_pixel();
        root.draw(&Text::new(
            name.to_string(),
            (px - ox - 4 * name.len() as i32, py - oy + 12),
            ("sans-serif", 17),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// What a figure file shows.
enum Figure<'a> {
    /// The paper's Fig. 3 panel: a phase per density at one demonstration count.
    Fig3 {
        phase: EvalPhase,
        title: &'a str,
        demos: usize,
    },
    /// A phase against demonstrations, a panel per density.
    DemosByDensity { phase: EvalPhase, title: &'a str },
    /// All preferences against demonstrations, a panel per phase.
    DemosByPhase,
    /// The mask-noise figure at one demonstration count.
    MaskNoise { demos: usize },
    /// Fig. 4: ambiguous against disambiguated instructions at one demonstration count.
    Fig4 { demos: usize },
    /// Fig. 5: zero-shot win rate, reward variance and regret per method, at one count.
    Fig5 {
        rows: &'a [(SummaryRow, Option<f64>)],
        demos: usize,
    },
    /// Win rate against epoch at one demonstration count, a panel per phase x preferences.
    Curves {
        curves: &'a [MeanCurve],
        demos: usize,
    },
    /// Performance profiles at one demonstration count, a panel per phase.
    Profiles {
        groups: &'a [MethodRuns],
        demos: usize,
    },
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    figure: &Figure,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    match figure {
        Figure::Fig3 {
            phase,
            title,
            demos,
        } => draw_fig3(root, rows, *phase, title, *demos),
        Figure::DemosByDensity { phase, title } => draw_demos_by_density(root, rows, *phase, title),
        Figure::DemosByPhase => draw_demos_by_phase(root, rows),
        Figure::MaskNoise { demos } => draw_mask_noise(root, rows, *demos),
        Figure::Fig4 { demos } => draw_fig4(root, rows, *demos),
        Figure::Fig5 { rows, demos } => {
            let these: Vec<(SummaryRow, Option<f64>)> = rows
                .iter()
                .filter(|(r, _)| r.demos == *demos)
                .cloned()
                .collect();
            draw_fig5(root, &these)
        }
        Figure::Curves { curves, demos } => draw_curves(root, curves, *demos),
        Figure::Profiles { groups, demos } => draw_profiles(root, groups, *demos),
    }
}

/// A standard-error whisker at `x` from `lo` to `hi`, with caps of half-width `cap` if given.
fn whisker<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x: f64,
    (lo, hi): (f64, f64),
    cap: Option<f64>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart.draw_series(std::iter::once(PathElement::new(
        [(x, lo), (x, hi)],
        BLACK.stroke_width(2),
    )))?;
    if let Some(c) = cap {
        for y in [lo, hi] {
            chart.draw_series(std::iter::once(PathElement::new(
                [(x - c, y), (x + c, y)],
                BLACK.stroke_width(2),
            )))?;
        }
    }
    Ok(())
}

/// A grey line at win rate 0.5 (chance).
fn chance_line<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    width: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart.draw_series(std::iter::once(PathElement::new(
        [(0.0, 0.5), (width, 0.5)],
        RGBColor(150, 150, 150).stroke_width(2),
    )))?;
    Ok(())
}

/// Panels of Fig. 4: (phase, caption).
const FIG4_PANELS: [(EvalPhase, &str); 2] = [
    (EvalPhase::Pretrain, "Train preferences (after pretraining)"),
    (EvalPhase::Finetuned, "Test preferences (after fine-tuning)"),
];

/// Bars of Fig. 4 within one method's slot: (instructions, label, offset of the bar's left edge).
const FIG4_BARS: [(&str, &str, f64); 2] =
    [("ambiguous", "AI", 0.12), ("disambiguated", "DI", 0.52)];

/// A lighter shade of `c` (the AI bars).
fn lighter(c: RGBColor) -> RGBColor {
    let mix = |v: u8| (v as u16 + (255 - v as u16) * 11 / 20) as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}

/// Fig. 4: win rate with ambiguous against disambiguated instructions at one demonstration
/// count, a panel per phase, a bar pair per method.
///
/// Long: one figure's panels and bars, drawn in order.
fn draw_fig4<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    demos: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let title = format!(
        "Fig. 4: ambiguous (AI) vs disambiguated (DI) instructions, {demos} demonstrations per preference"
    );
    let (legend, body) = frame(root, &title)?;
    let rows: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.demos == demos && r.density == "all" && r.instructions != "clear")
        .collect();
    let names = display_names(rows.iter().copied());
    let methods = series(
        rows.iter().copied(),
        |r| r.method_label(),
        |r| names.method(&r.method, r.lambda),
    );
    let grey = RGBColor(110, 110, 110);
    draw_legend(
        &legend,
        &[
            (
                "AI: ambiguous instructions (lighter)".to_string(),
                lighter(grey),
            ),
            ("DI: disambiguated instructions".to_string(), grey),
            (
                "bars: mean over seeds, whiskers: standard error".to_string(),
                BLACK,
            ),
        ],
    )?;
    let lowest = rows
        .iter()
        .map(|r| r.win_rate - r.win_rate_se)
        .filter(|v| v.is_finite())
        .fold(0.4f64, f64::min);
    let y_min = ((lowest - 0.05) * 10.0).floor().max(0.0) / 10.0;
    let n = methods.len().max(1) as f64;
    for (panel, (phase, caption)) in body.split_evenly((1, 2)).iter().zip(FIG4_PANELS) {
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(70)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n, y_min..1.0f64)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc("win rate (all preferences)")
            .label_style(("sans-serif", 15))
            .draw()?;
        chance_line(&mut chart, n)?;
        for (i, m) in methods.iter().enumerate() {
            let color = m.color;
            for (kind, tag, offset) in FIG4_BARS {
                let Some(r) = rows.iter().find(|r| {
                    r.phase == phase && r.method_label() == m.key && r.instructions == kind
                }) else {
                    continue;
                };
                let x0 = i as f64 + offset;
                let x1 = x0 + 0.36;
                let fill = if kind == "ambiguous" {
                    lighter(color)
                } else {
                    color
                };
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, y_min), (x1, r.win_rate)],
                    fill.filled(),
                )))?;
                let xm = (x0 + x1) / 2.0;
                let (lo, hi) = (r.win_rate - r.win_rate_se, r.win_rate + r.win_rate_se);
                whisker(&mut chart, xm, (lo, hi), Some(0.06))?;
                chart.draw_series(std::iter::once(Text::new(
                    format!("{tag} {:.3}", r.win_rate),
                    (x0, hi + 0.045),
                    ("sans-serif", 13),
                )))?;
            }
            // The method's name under its pair of bars, in pixels below the plotting area.
            let (px, py) = chart.backend_coord(&(i as f64 + 0.5, y_min));
            let (ox, oy) = root.get_base_pixel();
            let name = m.name.clone();
            root.draw(&Text::new(
                name.clone(),
                (px - ox - 4 * name.chars().count() as i32, py - oy + 12),
                ("sans-serif", 15),
            ))?;
        }
        if methods.is_empty() {
            chart.draw_series(std::iter::once(Text::new(
                "no finished runs with ambiguous or disambiguated instructions".to_string(),
                (0.05, (y_min + 1.0) / 2.0),
                ("sans-serif", 16),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Fig. 4: win rate with ambiguous (AI) and disambiguated (DI) instructions per method, on the
/// train preferences after pretraining and the test preferences after fine-tuning, one figure
/// per demonstration count: `dir/fig4-ambiguity-demos<D>.{png,svg}`. Nothing when no run has
/// ambiguous or disambiguated instructions.
pub fn fig4(rows: &[SummaryRow], dir: &Path) -> Result<()> {
    let demos = rows
        .iter()
        .filter(|r| r.instructions != "clear")
        .map(|r| r.demos);
    per_demo_count(rows, demos, dir, "fig4-ambiguity-demos", |demos| {
        Figure::Fig4 { demos }
    })
}

/// Panels of Fig. 5: (caption, axis label, higher is better).
const FIG5_PANELS: [(&str, &str, bool); 3] = [
    ("Win rate", "win rate", true),
    ("Reward variance", "variance of normalised reward", false),
    ("Regret", "regret", false),
];

fn draw_fig5<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[(SummaryRow, Option<f64>)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let demos = rows.first().map_or(0, |(r, _)| r.demos);
    let title = format!(
        "Fig. 5: zero-shot on the test preferences ({demos} demonstrations per preference, no fine-tuning)"
    );
    let (legend, body) = frame(root, &title)?;
    let names = display_names(rows.iter().map(|(r, _)| r));
    let entries: Vec<(String, RGBColor)> = rows
        .iter()
        .map(|(r, _)| (r.display(&names), method_color(&r.method)))
        .collect();
    draw_legend(&legend, &entries)?;
    let n = rows.len().max(1) as f64;
    for (k, (panel, (caption, axis, _))) in body
        .split_evenly((1, 3))
        .iter()
        .zip(FIG5_PANELS)
        .enumerate()
    {
        let value = |r: &SummaryRow| -> (f64, f64) {
            match k {
                0 => (r.win_rate, r.win_rate_se),
                1 => (r.reward_variance.unwrap_or(0.0), r.reward_variance_se),
                _ => (r.regret, r.regret_se),
            }
        };
        let top = rows
            .iter()
            .map(|(r, _)| {
                let (v, se) = value(r);
                v + se
            })
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let (y_min, y_max) = if k == 0 {
            let low = rows
                .iter()
                .map(|(r, _)| r.win_rate - r.win_rate_se)
                .fold(0.4f64, f64::min);
            (((low - 0.05) * 10.0).floor().max(0.0) / 10.0, 1.0)
        } else {
            (0.0, (top * 1.25).max(1e-9))
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(20)
            .y_label_area_size(75)
            .build_cartesian_2d(0.0..n, y_min..y_max)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc(axis)
            .y_label_formatter(&|v| {
                if k == 1 {
                    format!("{v:.1e}")
                } else {
                    format!("{v:.2}")
                }
            })
            .label_style(("sans-serif", 14))
            .draw()?;
        if k == 0 {
            chance_line(&mut chart, n)?;
        }
        for (i, (r, reduction)) in rows.iter().enumerate() {
            let (v, se) = value(r);
            let (x0, x1) = (i as f64 + 0.15, i as f64 + 0.85);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, y_min), (x1, v)],
                method_color(&r.method).filled(),
            )))?;
            whisker(&mut chart, (x0 + x1) / 2.0, (v - se, v + se), None)?;
            let text = match (k, reduction) {
                (2, Some(x)) => format!("{v:.3} ({:+.0}%)", -100.0 * x),
                (1, _) => format!("{v:.1e}"),
                _ => format!("{v:.3}"),
            };
            chart.draw_series(std::iter::once(Text::new(
                text,
                (x0, v + se + (y_max - y_min) * 0.06),
                ("sans-serif", 13),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Fig. 5: zero-shot win rate, reward variance and regret (bars: mean over seeds, whiskers:
/// standard error; regret bars labelled with the change against LC-RL) of runs evaluated
/// without fine-tuning, one figure per demonstration count: `dir/fig5-zero-shot-demos<D>`.
/// Nothing when no run is zero-shot only.
pub fn fig5(rows: &[(SummaryRow, Option<f64>)], dir: &Path) -> Result<()> {
    let demos = rows.iter().map(|(r, _)| r.demos);
    per_demo_count(&[], demos, dir, "fig5-zero-shot-demos", |demos| {
        Figure::Fig5 { rows, demos }
    })
}

/// Renders `figure(d)` into `dir/<stem><d>.{png,svg}` for each distinct count of `demos`;
/// nothing (not even `dir`) when there is none.
fn per_demo_count<'a>(
    rows: &[SummaryRow],
    demos: impl IntoIterator<Item = usize>,
    dir: &Path,
    stem: &str,
    figure: impl Fn(usize) -> Figure<'a>,
) -> Result<()> {
    let mut demos: Vec<usize> = demos.into_iter().collect();
    demos.sort_unstable();
    demos.dedup();
    if demos.is_empty() {
        return Ok(());
    }
    register_fonts()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for d in demos {
        render(rows, &figure(d), &dir.join(format!("{stem}{d}")))?;
    }
    Ok(())
}

/// Writes `stem.png` and `stem.svg`, each through a temporary file and a rename.
fn render(rows: &[SummaryRow], figure: &Figure, stem: &Path) -> Result<()> {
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
    draw_figure(
        &BitMapBackend::new(&tmp_png, size).into_drawing_area(),
        rows,
        figure,
    )
    .with_context(|| format!("drawing {}", png.display()))?;
    draw_figure(
        &SVGBackend::new(&tmp_svg, size).into_drawing_area(),
        rows,
        figure,
    )
    .with_context(|| format!("drawing {}", svg.display()))?;
    std::fs::rename(&tmp_png, &png).with_context(|| format!("writing {}", png.display()))?;
    std::fs::rename(&tmp_svg, &svg).with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// Panels of the learning-curve figure, left to right: (phase, preferences, caption).
const CURVE_PANELS: [(TrainingPhase, &str, &str); 3] = [
    (
        TrainingPhase::Pretrain,
        "train",
        "Train preferences, pretraining",
    ),
    (
        TrainingPhase::Pretrain,
        "test",
        "Test preferences during pretraining (zero-shot)",
    ),
    (
        TrainingPhase::Finetune,
        "test",
        "Test preferences, fine-tuning",
    ),
];

/// One line per method label (label, display name, method), in first-seen order, with its
/// colour, drawn into `legend`: (label, display name, colour).
fn method_lines<'a, DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    items: impl IntoIterator<Item = (&'a str, &'a str, &'a str)>,
) -> Result<Vec<(String, String, RGBColor)>>
where
    DB::ErrorType: 'static,
{
    let mut lines: Vec<(String, String, RGBColor)> = Vec::new();
    for (label, name, method) in items {
        if !lines.iter().any(|(l, _, _)| l == label) {
            lines.push((label.to_string(), name.to_string(), method_color(method)));
        }
    }
    let entries: Vec<(String, RGBColor)> = lines.iter().map(|(_, n, c)| (n.clone(), *c)).collect();
    draw_legend(legend, &entries)?;
    Ok(lines)
}

/// A panel of lines against a continuous x: its caption, ranges and axis descriptions (the y
/// one on the first panel only; `integer_x` labels x without decimals).
#[allow(clippy::too_many_arguments)]
fn line_panel<'a, DB: DrawingBackend>(
    panel: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
    first: bool,
    integer_x: bool,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(panel)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(if first { 60 } else { 40 })
        .build_cartesian_2d(x, y)?;
    let whole = |v: &f64| format!("{v:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(if first { y_desc } else { "" })
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .light_line_style(RGBColor(238, 238, 238))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15));
    if integer_x {
        mesh.x_label_formatter(&whole);
    }
    mesh.draw()?;
    Ok(chart)
}

/// A line through (x, y) with the band between its (lo, hi) shaded at `alpha`.
fn band_line<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: &[(f64, f64, f64, f64)],
    color: RGBColor,
    alpha: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let band: Vec<(f64, f64)> = points
        .iter()
        .map(|(x, _, _, hi)| (*x, *hi))
        .chain(points.iter().rev().map(|(x, _, lo, _)| (*x, *lo)))
        .collect();
    chart.draw_series(std::iter::once(Polygon::new(
        band,
        color.mix(alpha).filled(),
    )))?;
    chart.draw_series(LineSeries::new(
        points.iter().map(|(x, y, _, _)| (*x, *y)),
        color.stroke_width(3),
    ))?;
    Ok(())
}

/// Win rate against epoch at one demonstration count: a line per method (mean over seeds, a
/// shaded standard-error band), a panel per phase x preferences present.
fn draw_curves<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[MeanCurve],
    demos: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(
        root,
        &format!(
            "Learning curves, {demos} demonstrations per preference (win rate; mean ± standard error over seeds)"
        ),
    )?;
    let these: Vec<&MeanCurve> = curves.iter().filter(|c| c.demos == demos).collect();
    let lines = method_lines(
        &legend,
        these
            .iter()
            .map(|c| (c.label.as_str(), c.name.as_str(), c.method.as_str())),
    )?;
    let panels: Vec<(TrainingPhase, &str, &str)> = CURVE_PANELS
        .into_iter()
        .filter(|(phase, prefs, _)| {
            these
                .iter()
                .any(|c| c.phase == *phase && c.preferences == *prefs)
        })
        .collect();
    let values = these
        .iter()
        .flat_map(|c| c.points.iter())
        .flat_map(|p| [p.win_rate - p.win_rate_se, p.win_rate + p.win_rate_se])
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((0.5f64, 0.5f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let y_min = ((lo - 0.02) * 10.0).floor().max(0.0) / 10.0;
    let y_max = (((hi + 0.02) * 10.0).ceil() / 10.0).min(1.0);
    for (k, (panel, (phase, prefs, caption))) in body
        .split_evenly((1, panels.len().max(1)))
        .iter()
        .zip(&panels)
        .enumerate()
    {
        let in_panel: Vec<&&MeanCurve> = these
            .iter()
            .filter(|c| c.phase == *phase && c.preferences == *prefs)
            .collect();
        let last = in_panel
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.epoch))
            .max()
            .unwrap_or(1) as f64;
        let mut chart = line_panel(
            panel,
            caption,
            0.0..last,
            y_min..y_max,
            "epoch",
            "win rate",
            k == 0,
            true,
        )?;
        chance_line(&mut chart, last)?;
        for (label, _, color) in &lines {
            let Some(c) = in_panel.iter().find(|c| &c.label == label) else {
                continue;
            };
            let points: Vec<(f64, f64, f64, f64)> = c
                .points
                .iter()
                .map(|p| {
                    let e = p.epoch as f64;
                    (
                        e,
                        p.win_rate,
                        p.win_rate - p.win_rate_se,
                        p.win_rate + p.win_rate_se,
                    )
                })
                .collect();
            band_line(&mut chart, &points, *color, 0.18)?;
        }
    }
    root.present()?;
    Ok(())
}

/// The learning-curve figures, `dir/curves-demos<D>.{png,svg}` per demonstration count of
/// `curves`; nothing when there is no curve.
pub fn curves(curves: &[MeanCurve], dir: &Path) -> Result<()> {
    let demos = curves.iter().map(|c| c.demos);
    per_demo_count(&[], demos, dir, "curves-demos", |demos| Figure::Curves {
        curves,
        demos,
    })
}

/// Performance profiles at one demonstration count: per phase (the protocol's phases present), the share
/// of preferences whose win rate is at least each threshold, a line per method (mean over
/// seeds) with its 90% t band.
fn draw_profiles<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    groups: &[MethodRuns],
    demos: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(
        root,
        &format!(
            "Performance profiles, {demos} demonstrations per preference (share of preferences at or above a win rate; mean and 90% t band over seeds)"
        ),
    )?;
    let these: Vec<&MethodRuns> = groups.iter().filter(|g| g.demos == demos).collect();
    let lines = method_lines(
        &legend,
        these
            .iter()
            .map(|g| (g.label.as_str(), g.name.as_str(), g.method.as_str())),
    )?;
    let phases: Vec<EvalPhase> = EvalPhase::PROTOCOL
        .into_iter()
        .filter(|p| these.iter().any(|g| g.phase == *p))
        .collect();
    for (k, (panel, phase)) in body
        .split_evenly((1, phases.len().max(1)))
        .iter()
        .zip(&phases)
        .enumerate()
    {
        let mut chart = line_panel(
            panel,
            phase_description(*phase),
            0.0..1.0,
            0.0..1.0,
            "win rate at least",
            "share of preferences",
            k == 0,
            false,
        )?;
        for (label, _, color) in &lines {
            let Some(g) = these
                .iter()
                .find(|g| &g.label == label && g.phase == *phase)
            else {
                continue;
            };
            let points: Vec<(f64, f64, f64, f64)> = profile(g)
                .iter()
                .map(|p| {
                    (
                        p.threshold,
                        p.share,
                        p.interval.0.max(0.0),
                        p.interval.1.min(1.0),
                    )
                })
                .collect();
            band_line(&mut chart, &points, *color, 0.15)?;
        }
    }
    root.present()?;
    Ok(())
}

/// The performance-profile figures, `dir/profiles-demos<D>.{png,svg}` per demonstration count
/// of `groups`; nothing when there is none.
pub fn profiles(groups: &[MethodRuns], dir: &Path) -> Result<()> {
    let demos = groups.iter().map(|g| g.demos);
    per_demo_count(&[], demos, dir, "profiles-demos", |demos| {
        Figure::Profiles { groups, demos }
    })
}

pub use crate::records::FIG3_DEMOS;

/// The paper's Fig. 3 and the demonstration curves, of runs with clear instructions and
/// uncorrupted masks (ambiguity and mask noise have their own figures):
/// - `fig3a-train-pretrain`, `fig3b-test-finetuned`: win rate per density, a bar per method, at
///   [`FIG3_DEMOS`] demonstrations (the largest count when the sweep has no 10);
/// - with two or more demonstration counts, `demos.{png,svg}`: win rate on all preferences
///   against demonstrations (train after pretraining, test zero-shot, test fine-tuned), and
///   `demos-train-pretrain`, `demos-test-finetuned`: the same per density.
///
/// Panel (b) and the fine-tuned curves are left out when no run was fine-tuned.
pub fn fig3(all: &[SummaryRow], dir: &Path) -> Result<()> {
    register_fonts()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let rows: Vec<SummaryRow> = all
        .iter()
        .filter(|r| r.mask_noise.is_none() && r.instructions == "clear")
        .cloned()
        .collect();
    if rows.is_empty() && !all.is_empty() {
        // Every run has its own figure (ambiguity, mask noise): no empty Fig. 3.
        return Ok(());
    }
    let demos = counts(&rows);
    let at = if demos.contains(&FIG3_DEMOS) {
        FIG3_DEMOS
    } else {
        demos.last().copied().unwrap_or(FIG3_DEMOS)
    };
    // Zero-shot runs (no fine-tuning) would leave the fine-tuned panels empty.
    let finetuned = rows.is_empty() || rows.iter().any(|r| r.phase == EvalPhase::Finetuned);
    let mut figures = vec![(
        "fig3a-train-pretrain",
        Figure::Fig3 {
            phase: EvalPhase::Pretrain,
            title: "(a) Win rate on train preferences after pretraining",
            demos: at,
        },
    )];
    if finetuned {
        figures.push((
            "fig3b-test-finetuned",
            Figure::Fig3 {
                phase: EvalPhase::Finetuned,
                title: "(b) Win rate on test preferences after fine-tuning",
                demos: at,
            },
        ));
    }
    if demos.len() > 1 {
        figures.push(("demos", Figure::DemosByPhase));
        figures.push((
            "demos-train-pretrain",
            Figure::DemosByDensity {
                phase: EvalPhase::Pretrain,
                title: "Win rate on train preferences after pretraining, by density",
            },
        ));
        if finetuned {
            figures.push((
                "demos-test-finetuned",
                Figure::DemosByDensity {
                    phase: EvalPhase::Finetuned,
                    title: "Win rate on test preferences after fine-tuning, by density",
                },
            ));
        }
    }
    for (stem, figure) in &figures {
        render(&rows, figure, &dir.join(stem))?;
    }
    Ok(())
}

/// Panels of the mask-noise figure: (phase, which rate is varied, caption).
const NOISE_PANELS: [(EvalPhase, Rate, &str); 4] = [
    (
        EvalPhase::Pretrain,
        Rate::FalsePositive,
        "Train, pretrained: false positives",
    ),
    (
        EvalPhase::Pretrain,
        Rate::FalseNegative,
        "Train, pretrained: false negatives",
    ),
    (
        EvalPhase::Finetuned,
        Rate::FalsePositive,
        "Test, fine-tuned: false positives",
    ),
    (
        EvalPhase::Finetuned,
        Rate::FalseNegative,
        "Test, fine-tuned: false negatives",
    ),
];

/// The corruption rate on a mask-noise panel's x axis.
#[derive(Clone, Copy, PartialEq)]
enum Rate {
    FalsePositive,
    FalseNegative,
}

/// `(varied rate, other rate)` of a row: the oracle is (0, 0).
fn rates(row: &SummaryRow, rate: Rate) -> (f64, f64) {
    let (fp, fn_) = row.mask_noise.unwrap_or((0.0, 0.0));
    match rate {
        Rate::FalsePositive => (fp, fn_),
        Rate::FalseNegative => (fn_, fp),
    }
}

/// The mask-noise figure at one demonstration count: win rate against the false-positive and the
/// false-negative rate of the corrupted oracle masks, train and test.
///
/// Long: one figure's four panels, drawn in order.
fn draw_mask_noise<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[SummaryRow],
    demos: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (legend, body) = frame(
        root,
        &format!("Win rate under corrupted oracle masks ({demos} demonstrations per preference)"),
    )?;
    let rows: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.demos == demos && r.density == "all")
        .collect();
    // Lines: the oracle-mask methods; LC-RL (no masks) as a flat reference band.
    let names = display_names(rows.iter().copied());
    let lines = series(
        rows.iter()
            .copied()
            .filter(|r| r.method.info().uses_oracle_masks()),
        |r| r.method_label(),
        |r| names.method(&r.method, r.lambda),
    );
    let reference: Vec<&SummaryRow> = rows
        .iter()
        .copied()
        .filter(|r| r.method.info().is_unmasked_baseline())
        .collect();
    let max_rate = rows
        .iter()
        .filter_map(|r| r.mask_noise)
        .map(|(fp, fn_)| fp.max(fn_))
        .fold(0.1f64, f64::max);
    let lowest = rows
        .iter()
        .map(|r| r.win_rate - r.win_rate_se)
        .filter(|v| v.is_finite())
        .fold(0.3f64, f64::min);
    let y_min = ((lowest - 0.02) * 10.0).floor().max(0.0) / 10.0;
    let mut legend_entries = entries(&lines);
    if let Some(r) = reference.first() {
        legend_entries.push((
            format!("{} (no masks)", names.method(&r.method, r.lambda)),
            method_color(&r.method),
        ));
    }
    draw_legend(&legend, &legend_entries)?;
    let panels = body.split_evenly((1, NOISE_PANELS.len()));
    for (k, (panel, (phase, rate, caption))) in panels.iter().zip(NOISE_PANELS).enumerate() {
        let x_max = max_rate * 1.05;
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(if k == 0 { 60 } else { 40 })
            .build_cartesian_2d(-0.02f64..x_max, y_min..1.0f64)?;
        chart
            .configure_mesh()
            .x_desc(match rate {
                Rate::FalsePositive => "false-positive rate",
                Rate::FalseNegative => "false-negative rate",
            })
            .y_desc(if k == 0 {
                "win rate (all preferences)"
            } else {
                ""
            })
            .light_line_style(RGBColor(238, 238, 238))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()?;
        if let Some(r) = reference.iter().find(|r| r.phase == phase) {
            let color = method_color(&r.method);
            chart.draw_series(std::iter::once(Rectangle::new(
                [
                    (-0.02, r.win_rate - r.win_rate_se),
                    (x_max, r.win_rate + r.win_rate_se),
                ],
                color.mix(0.15).filled(),
            )))?;
            chart.draw_series(DashedLineSeries::new(
                [(-0.02, r.win_rate), (x_max, r.win_rate)],
                8,
                5,
                color.stroke_width(2),
            ))?;
        }
        for line in &lines {
            let mut points: Vec<(f64, f64, f64)> = rows
                .iter()
                .filter(|r| r.phase == phase && r.method_label() == line.key)
                .filter_map(|r| {
                    let (varied, other) = rates(r, rate);
                    (other == 0.0).then_some((varied, r.win_rate, r.win_rate_se))
                })
                .collect();
            if points.is_empty() {
                continue;
            }
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let color = line.color;
            if points.len() > 1 {
                let band: Vec<(f64, f64)> = points
                    .iter()
                    .map(|p| (p.0, p.1 + p.2))
                    .chain(points.iter().rev().map(|p| (p.0, p.1 - p.2)))
                    .collect();
                chart.draw_series(std::iter::once(Polygon::new(
                    band,
                    color.mix(0.18).filled(),
                )))?;
            }
            let line: Vec<(f64, f64)> = points.iter().map(|p| (p.0, p.1)).collect();
            chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(3)))?;
            chart.draw_series(line.into_iter().map(|p| Circle::new(p, 4, color.filled())))?;
        }
    }
    root.present()?;
    Ok(())
}

/// The mask-noise figure, `dir/fig-mask-noise-demos<D>.{png,svg}` for every demonstration count
/// that has runs with corrupted oracle masks (nothing when the sweep has none): win rate on all
/// preferences against each rate (the other held at 0), train preferences after pretraining and
/// test preferences after fine-tuning, one line per oracle-mask method, LC-RL as a reference.
pub fn mask_noise(rows: &[SummaryRow], dir: &Path) -> Result<()> {
    let demos = rows
        .iter()
        .filter(|r| r.mask_noise.is_some())
        .map(|r| r.demos);
    per_demo_count(rows, demos, dir, "fig-mask-noise-demos", |demos| {
        Figure::MaskNoise { demos }
    })
}
