//! The Pareto fronts of a sweep: every run as a dot, the non-dominated runs as the
//! front, and the best setting named (highest recall x precision on the front; highest
//! success rate on the front with collateral damage <= [`COLLATERAL_LIMIT`]).

use std::path::Path;

use anyhow::Result;

use crate::sweep::plots::{axis, plot_err};
use crate::sweep::records::{RunRecord, metric};

/// Largest collateral damage rate of the "best harvest" setting, fraction.
pub const COLLATERAL_LIMIT: f64 = 0.05;

/// Indices of the non-dominated points when maximising both coordinates: no other point
/// is at least as good in both and better in one. Ties (equal points) all stay.
#[must_use]
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (a, b) = points[i];
            !points.iter().any(|&(x, y)| x >= a && y >= b && (x > a || y > b))
        })
        .collect()
}

/// The first index with the largest score (ties go to the lowest run).
fn first_max(indices: impl Iterator<Item = usize>, score: impl Fn(usize) -> f64) -> Option<usize> {
    indices.fold(None, |best: Option<usize>, i| match best {
        Some(b) if score(b) >= score(i) => Some(b),
        _ => Some(i),
    })
}

/// A run on a Pareto plot.
#[derive(Debug, Clone)]
pub(crate) struct Dot {
    pub(crate) run: usize,
    pub(crate) key: String,
    pub(crate) x: f64,
    pub(crate) y: f64,
}

/// What a Pareto plot shows: its file, title and axis labels.
pub(crate) struct ParetoSpec {
    pub(crate) file: &'static str,
    pub(crate) title: &'static str,
    pub(crate) x_label: &'static str,
    pub(crate) y_label: &'static str,
}

/// Result of one Pareto analysis.
pub(crate) struct Pareto {
    pub(crate) spec: ParetoSpec,
    pub(crate) dots: Vec<Dot>,
    pub(crate) front: Vec<usize>,
    pub(crate) best: Option<usize>,
    pub(crate) best_text: String,
}

/// Recall against precision of the runs with perception figures.
pub(crate) fn pareto_recall_precision(records: &[RunRecord]) -> Option<Pareto> {
    let dots: Vec<Dot> = records
        .iter()
        .filter_map(|r| {
            Some(Dot { run: r.run, key: r.key.clone(), x: metric(r, "perception.recall")?, y: metric(r, "perception.precision")? })
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (d.x, d.y)).collect::<Vec<_>>());
    let best = first_max(front.iter().copied(), |i| dots[i].x * dots[i].y);
    let best_text = best.map_or_else(String::new, |i| {
        let d = &dots[i];
        format!("run {} ({}): recall {:.3}, precision {:.3} (recall x precision {:.3})", d.run, d.key, d.x, d.y, d.x * d.y)
    });
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_recall_precision.svg",
            title: "perception: recall vs precision",
            x_label: "recall",
            y_label: "precision",
        },
        dots,
        front,
        best,
        best_text,
    })
}

/// Success rate against collateral damage of the runs.
pub(crate) fn pareto_success_damage(records: &[RunRecord]) -> Option<Pareto> {
    // Plotted as (collateral, success); the front maximises (success, -collateral).
    let dots: Vec<Dot> = records
        .iter()
        .filter_map(|r| {
            Some(Dot {
                run: r.run,
                key: r.key.clone(),
                x: metric(r, "harvest.collateral_damage_rate")?,
                y: metric(r, "harvest.success_rate")?,
            })
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (-d.x, d.y)).collect::<Vec<_>>());
    let best = first_max(front.iter().copied().filter(|&i| dots[i].x <= COLLATERAL_LIMIT), |i| dots[i].y);
    let best_text = best.map_or_else(
        || format!("no run on the front has collateral damage <= {:.0} %", 100.0 * COLLATERAL_LIMIT),
        |i| {
            let d = &dots[i];
            format!("run {} ({}): success {:.1} %, collateral damage {:.1} %", d.run, d.key, 100.0 * d.y, 100.0 * d.x)
        },
    );
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_success_damage.svg",
            title: "harvest: success vs collateral damage",
            x_label: "collateral damage rate",
            y_label: "success rate",
        },
        dots,
        front,
        best,
        best_text,
    })
}

/// Draws a Pareto plot (SVG) into `path`.
pub(crate) fn draw_pareto(p: &Pareto, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (700, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let fraction_x = p.spec.file != "pareto_success_damage.svg";
    let mut chart = ChartBuilder::on(&root)
        .caption(p.spec.title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(axis(p.dots.iter().map(|d| d.x).chain([0.0]), fraction_x), axis(p.dots.iter().map(|d| d.y), true))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(p.spec.x_label).y_desc(p.spec.y_label).draw().map_err(plot_err)?;
    chart.draw_series(p.dots.iter().map(|d| Circle::new((d.x, d.y), 3, RGBColor(150, 150, 150).filled()))).map_err(plot_err)?;
    let mut front: Vec<(f64, f64)> = p.front.iter().map(|&i| (p.dots[i].x, p.dots[i].y)).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    chart
        .draw_series(LineSeries::new(front.clone(), RED.stroke_width(2)))
        .map_err(plot_err)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart.draw_series(front.iter().map(|&q| Circle::new(q, 5, RED.filled()))).map_err(plot_err)?;
    if let Some(b) = p.best {
        let d = &p.dots[b];
        chart
            .draw_series([Circle::new((d.x, d.y), 9, GREEN.stroke_width(3))])
            .map_err(plot_err)?
            .label(format!("best: run {}", d.run))
            .legend(|(x, y)| Circle::new((x + 10, y), 5, GREEN.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn pareto_front_keeps_exactly_the_non_dominated_points() {
        // (1,1) dominates (0.5,0.5) and (1,0.5); (0.2,2) and (2,0.2) trade off; (2,0.2) twice: both stay.
        let pts = [(1.0, 1.0), (0.5, 0.5), (1.0, 0.5), (0.2, 2.0), (2.0, 0.2), (2.0, 0.2), (0.1, 1.9)];
        assert_eq!(pareto_front(&pts), vec![0, 3, 4, 5]);
        assert!(pareto_front(&[]).is_empty());
    }

    fn record(run: usize, success: f64, collateral: f64) -> RunRecord {
        RunRecord {
            run,
            key: format!("run{run}"),
            seed: 1,
            params: serde_json::Map::new(),
            report: Some(serde_json::json!({"harvest": {"success_rate": success, "collateral_damage_rate": collateral}})),
            error: None,
            gates_failed: Vec::new(),
            wall_s: 0.0,
        }
    }

    #[test]
    fn the_best_harvest_is_the_most_successful_front_point_within_the_collateral_limit() {
        // Run 2 has the highest success but 10 % collateral; runs 1 and 3 tie inside the limit.
        let recs = [record(0, 0.5, 0.0), record(1, 0.8, 0.04), record(2, 0.95, 0.10), record(3, 0.8, 0.04), record(4, 0.7, 0.06)];
        let p = pareto_success_damage(&recs).unwrap();
        let front: Vec<usize> = p.front.iter().map(|&i| p.dots[i].run).collect();
        assert_eq!(front, [0, 1, 2, 3]);
        assert_eq!(p.best.map(|i| p.dots[i].run), Some(1));
        assert!(p.best_text.contains("run 1") && p.best_text.contains("80.0 %"), "{}", p.best_text);
        let none = pareto_success_damage(&[record(0, 0.9, 0.2)]).unwrap();
        assert!(none.best.is_none() && none.best_text.contains("no run"), "{}", none.best_text);
        assert!(pareto_recall_precision(&recs).is_none(), "no perception figures");
    }
}
