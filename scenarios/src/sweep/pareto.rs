//! The Pareto fronts of a sweep: every run as a dot, the non-dominated runs as the
//! front, and the best setting named (highest recall x precision on the front; highest
//! success rate on the front with collateral damage <= [`COLLATERAL_LIMIT`]).

use std::path::Path;

use anyhow::Result;

use crate::sweep::plots::{axis, plot_err};
use crate::sweep::points::Point;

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

/// A parameter point on a Pareto plot: its pooled figures and their 95 % intervals.
#[derive(Debug, Clone)]
pub(crate) struct Dot {
    pub(crate) key: String,
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) x_ci: [f64; 2],
    pub(crate) y_ci: [f64; 2],
    /// Spears behind the y figure per seed (to turn trials into seeds).
    pub(crate) per_seed: f64,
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

/// The verdict on the best point against the runner-up by score: named when their
/// intervals do not overlap, otherwise not resolved, with the seeds that would resolve
/// it at the observed rates.
fn verdict(dots: &[Dot], best: usize, runner_up: Option<usize>, score: impl Fn(&Dot) -> (f64, [f64; 2]), what: &str) -> (bool, String) {
    let b = &dots[best];
    let Some(r) = runner_up.map(|i| &dots[i]) else {
        return (true, format!("{} (the only candidate)", b.key));
    };
    let ((sb, cb), (sr, cr)) = (score(b), score(r));
    if !crate::stats::overlaps(cb, cr) {
        return (
            true,
            format!(
                "{}: {what} {:.3} [{:.3}, {:.3}], ahead of {} at {:.3} [{:.3}, {:.3}]",
                b.key, sb, cb[0], cb[1], r.key, sr, cr[0], cr[1]
            ),
        );
    }
    let more = crate::stats::trials_to_resolve(sb, sr).map_or_else(
        || "the observed rates are equal".to_owned(),
        |n| format!("about {} seeds per point would resolve it at the observed rates", (n as f64 / b.per_seed.max(1.0)).ceil()),
    );
    (
        false,
        format!(
            "not resolved: {} ({what} {:.3} [{:.3}, {:.3}]) and the runner-up {} ({:.3} [{:.3}, {:.3}]) overlap; {more}",
            b.key, sb, cb[0], cb[1], r.key, sr, cr[0], cr[1]
        ),
    )
}

pub(crate) fn pareto_recall_precision(points: &[Point]) -> Option<Pareto> {
    let dots: Vec<Dot> = points
        .iter()
        .filter(|p| p.seeds > 0 && p.perception.harvestable > 0)
        .map(|p| Dot {
            key: p.key.clone(),
            x: p.perception.recall,
            y: p.perception.precision,
            x_ci: p.perception.recall_ci95,
            y_ci: p.perception.precision_ci95,
            per_seed: p.perception.harvestable as f64 / p.seeds as f64,
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (d.x, d.y)).collect::<Vec<_>>());
    let score = |i: usize| dots[i].x * dots[i].y;
    let best = first_max(front.iter().copied(), score);
    let runner_up = best.and_then(|b| first_max((0..dots.len()).filter(|&i| i != b), score));
    let best_text = best.map_or_else(String::new, |i| {
        // The product's interval from the ends of both intervals.
        let prod = |d: &Dot| (d.x * d.y, [d.x_ci[0] * d.y_ci[0], d.x_ci[1] * d.y_ci[1]]);
        verdict(&dots, i, runner_up, prod, "recall x precision").1
    });
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_recall_precision.svg",
            title: "perception: recall vs precision (pooled per point)",
            x_label: "recall",
            y_label: "precision",
        },
        dots,
        front,
        best,
        best_text,
    })
}

pub(crate) fn pareto_success_damage(points: &[Point]) -> Option<Pareto> {
    // Plotted as (collateral, success); the front maximises (success, -collateral).
    let dots: Vec<Dot> = points
        .iter()
        .filter(|p| p.seeds > 0)
        .map(|p| Dot {
            key: p.key.clone(),
            x: p.harvest.collateral_damage_rate,
            y: p.harvest.success_rate,
            x_ci: p.harvest.collateral_damage_ci95,
            y_ci: p.harvest.success_ci95,
            per_seed: p.harvest.harvestable as f64 / p.seeds as f64,
        })
        .collect();
    if dots.is_empty() {
        return None;
    }
    let front = pareto_front(&dots.iter().map(|d| (-d.x, d.y)).collect::<Vec<_>>());
    let within = |i: &usize| dots[*i].x <= COLLATERAL_LIMIT;
    let best = first_max(front.iter().copied().filter(within), |i| dots[i].y);
    let runner_up = best.and_then(|b| first_max((0..dots.len()).filter(|&i| i != b).filter(within), |i| dots[i].y));
    let best_text = best.map_or_else(
        || format!("no point on the front has collateral damage <= {:.0} %", 100.0 * COLLATERAL_LIMIT),
        |i| verdict(&dots, i, runner_up, |d| (d.y, d.y_ci), "success").1,
    );
    Some(Pareto {
        spec: ParetoSpec {
            file: "pareto_success_damage.svg",
            title: "harvest: success vs collateral damage (pooled per point)",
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
        .build_cartesian_2d(
            axis(p.dots.iter().flat_map(|d| [d.x_ci[0], d.x_ci[1]]).chain([0.0]), fraction_x),
            axis(p.dots.iter().flat_map(|d| [d.y_ci[0], d.y_ci[1]]), true),
        )
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc(p.spec.x_label).y_desc(p.spec.y_label).draw().map_err(plot_err)?;
    let grey = RGBColor(150, 150, 150);
    chart
        .draw_series(p.dots.iter().flat_map(|d| {
            [
                PathElement::new(vec![(d.x_ci[0], d.y), (d.x_ci[1], d.y)], grey),
                PathElement::new(vec![(d.x, d.y_ci[0]), (d.x, d.y_ci[1])], grey),
            ]
        }))
        .map_err(plot_err)?;
    chart.draw_series(p.dots.iter().map(|d| Circle::new((d.x, d.y), 3, grey.filled()))).map_err(plot_err)?;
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
            .label(if p.best_text.starts_with("not resolved") { "best (not resolved)".to_owned() } else { format!("best: {}", d.key) })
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
    use crate::sweep::points::pool_point;

    #[test]
    fn pareto_front_keeps_exactly_the_non_dominated_points() {
        // (1,1) dominates (0.5,0.5) and (1,0.5); (0.2,2) and (2,0.2) trade off; (2,0.2) twice: both stay.
        let pts = [(1.0, 1.0), (0.5, 0.5), (1.0, 0.5), (0.2, 2.0), (2.0, 0.2), (2.0, 0.2), (0.1, 1.9)];
        assert_eq!(pareto_front(&pts), vec![0, 3, 4, 5]);
        assert!(pareto_front(&[]).is_empty());
    }

    /// A point of `n` harvestable spears with `k` harvested, and `c` of `m` non-targets hit.
    fn point(key: &str, k: usize, n: usize, c: usize, m: usize) -> Point {
        let report = serde_json::json!({
            "spears": {"total": n + m, "harvestable": n},
            "harvest": {"harvested": k, "collateral": {"non_target": m, "damaged": c}},
        });
        pool_point(key.into(), serde_json::Map::new(), 0, &[&report])
    }

    #[test]
    fn the_best_harvest_is_named_only_when_its_interval_clears_the_runner_up() {
        // "c" has the highest success but 10 % collateral; "b" is best within the limit and
        // far ahead of "a" and "d".
        let pts = [point("a", 50, 100, 0, 100), point("b", 95, 100, 4, 100), point("c", 99, 100, 10, 100), point("d", 60, 100, 6, 100)];
        let p = pareto_success_damage(&pts).unwrap();
        let front: Vec<&str> = p.front.iter().map(|&i| p.dots[i].key.as_str()).collect();
        assert_eq!(front, ["a", "b", "c"]);
        assert_eq!(p.best.map(|i| p.dots[i].key.as_str()), Some("b"));
        assert!(p.best_text.starts_with("b: success 0.950") && p.best_text.contains("ahead of a"), "{}", p.best_text);
        // 9 of 10 against 8 of 10: the intervals overlap, so no winner is named, and the
        // seeds that would separate 90 % from 80 % are estimated (about 196 spears, 10 a seed).
        let close = [point("x", 9, 10, 0, 10), point("y", 8, 10, 0, 10)];
        let p = pareto_success_damage(&close).unwrap();
        assert!(p.best_text.starts_with("not resolved") && p.best_text.contains("about 20 seeds"), "{}", p.best_text);
        let none = pareto_success_damage(&[point("z", 9, 10, 2, 10)]).unwrap();
        assert!(none.best.is_none() && none.best_text.contains("no point"), "{}", none.best_text);
    }
}
