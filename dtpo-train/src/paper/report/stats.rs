//! Means, standard errors, quartiles and curves averaged over seeds.

/// The arithmetic mean (`None` when empty).
pub(crate) fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The standard error of the mean: the sample standard deviation (n − 1) over √n
/// (`None` for fewer than two values).
pub(crate) fn sem(xs: &[f64]) -> Option<f64> {
    let n = xs.len();
    if n < 2 {
        return None;
    }
    let m = mean(xs)?;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    Some((var / n as f64).sqrt())
}

/// The median (the mean of the middle two for an even count); NaN for none.
pub(crate) fn median(x: &[f64]) -> f64 {
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// The `q`-quantile of sorted values, linearly interpolated (NumPy's default).
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = q.clamp(0.0, 1.0) * (n - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// A box plot's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BoxStats {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    /// Lowest value ≥ q1 − 1.5 IQR.
    pub whisker_lo: f64,
    /// Highest value ≤ q3 + 1.5 IQR.
    pub whisker_hi: f64,
    pub n: usize,
}

impl BoxStats {
    pub(crate) fn of(values: &[f64]) -> Option<BoxStats> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let (q1, median, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
        let iqr = q3 - q1;
        let (lo_fence, hi_fence) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let whisker_lo = v.iter().copied().find(|x| *x >= lo_fence).unwrap_or(q1);
        let whisker_hi = v.iter().rev().copied().find(|x| *x <= hi_fence).unwrap_or(q3);
        Some(BoxStats {
            q1,
            median,
            q3,
            whisker_lo,
            whisker_hi,
            n: v.len(),
        })
    }
}

/// Linear interpolation of the curve `(xs, ys)` (strictly increasing `xs`) at `x` inside its range.
pub(crate) fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let i = xs.partition_point(|v| *v < x);
    if i == 0 {
        return ys[0];
    }
    if i >= xs.len() {
        return ys[ys.len() - 1];
    }
    let (x0, x1, y0, y1) = (xs[i - 1], xs[i], ys[i - 1], ys[i]);
    if x1 == x0 {
        y1
    } else {
        y0 + (x - x0) / (x1 - x0) * (y1 - y0)
    }
}

/// Finite points sorted by x, one per x (the last one given).
fn clean(points: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>) {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut xs: Vec<f64> = Vec::with_capacity(p.len());
    let mut ys: Vec<f64> = Vec::with_capacity(p.len());
    for (x, y) in p {
        if xs.last() == Some(&x) {
            *ys.last_mut().unwrap_or(&mut 0.0) = y;
        } else {
            xs.push(x);
            ys.push(y);
        }
    }
    (xs, ys)
}

/// A curve averaged over seeds.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MeanCurve {
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    /// Standard error over seeds at each x (`None` with one seed).
    pub sem: Vec<Option<f64>>,
    /// Seeds averaged.
    pub seeds: usize,
    /// Whether the seeds' points were interpolated onto a common grid.
    pub interpolated: bool,
}

/// Averages per-seed curves: if every seed has the same x values they are averaged point by
/// point; otherwise each seed is linearly interpolated onto `grid_points` evenly spaced x values
/// over the range every seed covers (from the latest first x to the earliest last x).
pub(crate) fn mean_curve(seeds: &[Vec<(f64, f64)>], grid_points: usize) -> Option<MeanCurve> {
    let curves: Vec<(Vec<f64>, Vec<f64>)> = seeds.iter().map(|s| clean(s)).filter(|(x, _)| !x.is_empty()).collect();
    let first = curves.first()?;
    let same_grid = curves.iter().all(|(x, _)| *x == first.0);
    let (grid, interpolated) = if same_grid {
        (first.0.clone(), false)
    } else {
        let lo = curves.iter().map(|(x, _)| x[0]).fold(f64::NEG_INFINITY, f64::max);
        let hi = curves.iter().map(|(x, _)| x[x.len() - 1]).fold(f64::INFINITY, f64::min);
        if hi < lo {
            return None;
        }
        let n = grid_points.max(2);
        let grid = if hi == lo {
            vec![lo]
        } else {
            (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
        };
        (grid, true)
    };
    let mut mean_ys = Vec::with_capacity(grid.len());
    let mut sems = Vec::with_capacity(grid.len());
    for (i, &x) in grid.iter().enumerate() {
        let at: Vec<f64> = curves
            .iter()
            .map(|(xs, ys)| if same_grid { ys[i] } else { interpolate(xs, ys, x) })
            .collect();
        mean_ys.push(mean(&at).unwrap_or(f64::NAN));
        sems.push(sem(&at));
    }
    Some(MeanCurve {
        x: grid,
        mean: mean_ys,
        sem: sems,
        seeds: curves.len(),
        interpolated,
    })
}
