//! The scaling experiment's plot: env steps/s, transitions ingested/s and learner updates/s
//! against the number of actors, from the CSV `deploy/scaling.sh` writes.

use std::path::Path;

use anyhow::{Context, Result, bail};

/// One row of the CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Actor processes.
    pub actors: u32,
    /// Env steps per second (all actors).
    pub env_steps_per_s: f64,
    /// Transitions the replay server took in per second.
    pub ingested_per_s: f64,
    /// Learner updates per second.
    pub updates_per_s: f64,
}

/// Reads the CSV (header `actors,env_steps_per_s,ingested_per_s,updates_per_s,cores`).
pub fn read(csv: &Path) -> Result<(Vec<Row>, u32)> {
    let text =
        std::fs::read_to_string(csv).with_context(|| format!("reading {}", csv.display()))?;
    let mut rows = Vec::new();
    let mut cores = 0;
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() < 5 {
            bail!(
                "{}:{}: expected 5 columns, found {}",
                csv.display(),
                n + 1,
                f.len()
            );
        }
        let num = |i: usize| -> Result<f64> {
            f[i].parse::<f64>().with_context(|| {
                format!(
                    "{}:{}: column {} is not a number",
                    csv.display(),
                    n + 1,
                    i + 1
                )
            })
        };
        rows.push(Row {
            actors: num(0)? as u32,
            env_steps_per_s: num(1)?,
            ingested_per_s: num(2)?,
            updates_per_s: num(3)?,
        });
        cores = num(4)? as u32;
    }
    if rows.is_empty() {
        bail!("{}: no rows", csv.display());
    }
    Ok((rows, cores))
}

/// Reads one figure of a row.
type Column = fn(&Row) -> f64;

/// Writes the plot of `csv` to `png`.
pub fn plot(csv: &Path, png: &Path) -> Result<()> {
    use plotters::prelude::*;
    let (rows, cores) = read(csv)?;
    throng_shared::plot::register_font();
    let root = BitMapBackend::new(png, (900, 560)).into_drawing_area();
    root.fill(&WHITE).context("drawing")?;
    let max_actors = rows.iter().map(|r| r.actors).max().unwrap_or(1);
    let max_y = rows
        .iter()
        .flat_map(|r| [r.env_steps_per_s, r.ingested_per_s, r.updates_per_s])
        .fold(1.0f64, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("throng scaling on a {cores}-core machine"),
            ("sans-serif", 24),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(0u32..max_actors + 1, (0.5f64..max_y * 2.0).log_scale())
        .context("drawing")?;
    chart
        .configure_mesh()
        .x_desc("actor processes")
        .y_desc("per second (log scale)")
        .draw()
        .context("drawing")?;
    let series: [(&str, RGBColor, Column); 3] = [
        ("env steps/s", BLUE, |r| r.env_steps_per_s),
        ("transitions ingested/s", GREEN, |r| r.ingested_per_s),
        ("learner updates/s", RED, |r| r.updates_per_s),
    ];
    for (label, color, value) in series {
        let points: Vec<(u32, f64)> = rows.iter().map(|r| (r.actors, value(r).max(0.5))).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
            .context("drawing")?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 4, color.filled())),
            )
            .context("drawing")?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .context("drawing")?;
    root.present().context("writing the PNG")?;
    Ok(())
}
