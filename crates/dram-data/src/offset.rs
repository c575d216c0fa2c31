//! The constant offset of a joint's error: the one vector that, taken away
//! from every frame's error, leaves the smallest APE.
//!
//! A forecast whose joint sits 2 cm to the left of the recording for a whole
//! session (a posture it never recovered, a rest pose of another person) has
//! an APE of at least 2 cm however well it moves. [`constant_offset`] splits
//! such an error into that constant part and what is left: for the error
//! vectors `e_t = p^_t - p_t` (cm) it finds the `c` minimising
//! `(1/T) sum_t |e_t - c|`, the *geometric median* of the `e_t`, and reports
//! both `c` and that minimum (the APE less the constant offset). The mean of
//! the `e_t` would minimise the mean *square*; APE is a mean distance, so
//! the median is the offset that APE itself would pick, and the APE left is
//! never above the APE (the zero offset is a candidate).
//!
//! The median has no closed form; Weiszfeld's iteration finds it
//! (`c <- sum_t w_t e_t / sum_t w_t` with `w_t = 1 / |e_t - c|`, from the
//! mean), which lowers the mean distance at every step. Plain Weiszfeld
//! sticks at a data point it lands on, median or not; the step here is
//! Vardi and Zhang's (2000), which leaves such a point when a direction
//! lowers the mean distance and stops there when none does. Towards a
//! median that is a data point the steps crawl, so the data point nearest
//! the last step, the mean and zero are tried at the end too and the best
//! is kept; they crawl beside one too, so Newton steps (each kept only if
//! it lowers the mean distance) finish the iteration. Deterministic: the
//! same vectors in the same order give the same bits.

/// A set of error vectors split into a constant offset and what is left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offset {
    /// The constant offset `c`, cm (`[0, 0, 0]` for no vectors).
    pub offset: [f64; 3],
    /// `(1/T) sum_t |e_t - c|`, cm: the mean distance left (0 for no
    /// vectors).
    pub mean_distance: f64,
}

/// Iterations of Weiszfeld's step at most.
const MAX_ITERATIONS: usize = 500;

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Newton steps at most, after Weiszfeld's.
const NEWTON_STEPS: usize = 30;

/// The solution `x` of `(a + eps I) x = b` for the symmetric positive
/// semi-definite 3x3 `a` (`eps` a 1e-12 of its trace, so that the points of
/// a line still give a step along it), by Cramer's rule; `None` when that is
/// not finite.
fn solve3(mut a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let eps = 1e-12 * (a[0][0] + a[1][1] + a[2][2]);
    for (i, row) in a.iter_mut().enumerate() {
        row[i] += eps;
    }
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    let x = [0, 1, 2].map(|k| {
        let mut m = a;
        for (row, bi) in m.iter_mut().zip(b) {
            row[k] = bi;
        }
        det(m) / d
    });
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// `(1/T) sum_t |e_t - c|` (0 for no vectors).
pub fn mean_distance(errors: &[[f64; 3]], c: [f64; 3]) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    errors.iter().map(|&e| dist(e, c)).sum::<f64>() / errors.len() as f64
}

/// The geometric median of `errors` (`[T]` vectors, cm) and the mean
/// distance to it; see the module documentation. Non-finite vectors give a
/// non-finite mean distance.
pub fn constant_offset(errors: &[[f64; 3]]) -> Offset {
    if errors.is_empty() {
        return Offset { offset: [0.0; 3], mean_distance: 0.0 };
    }
    let n = errors.len() as f64;
    let mut mean = [0.0; 3];
    for e in errors {
        for k in 0..3 {
            mean[k] += e[k];
        }
    }
    let mean = mean.map(|v| v / n);
    // The scale below which two points count as one: far below a tenth of a
    // millimetre at any error size.
    let spread = mean_distance(errors, mean);
    let tiny = 1e-12 * (1.0 + spread);
    let mut c = mean;
    for _ in 0..MAX_ITERATIONS {
        // Vardi and Zhang's step: the points at `c` (`at`) are left out of
        // Weiszfeld's weights; `r` is the length of the sum of the unit
        // vectors from `c` to the others. If `r <= at` no direction lowers
        // the mean distance and `c` is the median; otherwise the step
        // moves towards the others' Weiszfeld point by `1 - at / r`.
        let (mut num, mut den, mut pull, mut at) = ([0.0; 3], 0.0, [0.0; 3], 0usize);
        for &e in errors {
            let d = dist(e, c);
            if d <= tiny {
                at += 1;
                continue;
            }
            let w = 1.0 / d;
            for k in 0..3 {
                num[k] += w * e[k];
                pull[k] += w * (e[k] - c[k]);
            }
            den += w;
        }
        if at == errors.len() {
            break;
        }
        let weiszfeld = num.map(|v| v / den);
        let next = if at == 0 {
            weiszfeld
        } else {
            let r = norm(pull);
            if r <= at as f64 {
                break;
            }
            let keep = at as f64 / r;
            [0, 1, 2].map(|k| (1.0 - keep) * weiszfeld[k] + keep * c[k])
        };
        let step = dist(next, c);
        c = next;
        if step.is_nan() || step <= 1e-10 * (1.0 + spread) {
            break;
        }
    }
    // Towards a median just beside a data point the steps crawl as well
    // (its pull nearly holds them): Newton's method on the mean distance
    // (convex, and smooth away from the data points) takes them the rest
    // of the way, each step halved until it lowers the mean distance and
    // the polish over when none does.
    let mut m = mean_distance(errors, c);
    for _ in 0..NEWTON_STEPS {
        let (mut grad, mut hess) = ([0.0; 3], [[0.0; 3]; 3]);
        for &e in errors {
            let v = [c[0] - e[0], c[1] - e[1], c[2] - e[2]];
            let d = norm(v);
            if d <= tiny {
                continue;
            }
            let u = v.map(|x| x / d);
            for i in 0..3 {
                grad[i] += u[i];
                for j in 0..3 {
                    hess[i][j] += (f64::from(u8::from(i == j)) - u[i] * u[j]) / d;
                }
            }
        }
        let Some(s) = solve3(hess, grad.map(|g| -g)) else { break };
        let mut t = 1.0;
        let mut lowered = false;
        for _ in 0..40 {
            let next = [0, 1, 2].map(|k| c[k] + t * s[k]);
            let mn = mean_distance(errors, next);
            if mn < m {
                (c, m, lowered) = (next, mn, true);
                break;
            }
            t *= 0.5;
        }
        if !lowered {
            break;
        }
    }
    // Towards a median on a data point the steps crawl: try that point.
    let nearest = errors.iter().copied().fold(errors[0], |best, e| if dist(e, c) < dist(best, c) { e } else { best });
    let mut best = Offset { offset: c, mean_distance: mean_distance(errors, c) };
    for cand in [nearest, mean, [0.0; 3]] {
        let m = mean_distance(errors, cand);
        if m < best.mean_distance {
            best = Offset { offset: cand, mean_distance: m };
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn no_vectors_have_no_offset() {
        assert_eq!(constant_offset(&[]), Offset { offset: [0.0; 3], mean_distance: 0.0 });
    }

    #[test]
    fn a_constant_error_is_all_offset() {
        let e = vec![[2.0, -1.0, 0.5]; 7];
        let o = constant_offset(&e);
        assert_eq!(o.offset, [2.0, -1.0, 0.5]);
        assert_eq!(o.mean_distance, 0.0);
    }

    #[test]
    fn the_median_of_a_line_is_its_middle_point() {
        // On a line the geometric median is the ordinary median: (1, 0, 0),
        // a data point, where Weiszfeld's iteration alone crawls.
        let e = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0]];
        let o = constant_offset(&e);
        assert!(dist(o.offset, [1.0, 0.0, 0.0]) < 1e-9, "{o:?}");
        assert!(close(o.mean_distance, 5.0 / 3.0, 1e-9), "{o:?}");
    }

    #[test]
    fn the_median_of_a_square_is_its_centre() {
        // Corners of a square of side 2 centred at (3, 1, -2): every corner
        // is sqrt(2) from the centre.
        let e = [[2.0, 0.0, -2.0], [4.0, 0.0, -2.0], [4.0, 2.0, -2.0], [2.0, 2.0, -2.0]];
        let o = constant_offset(&e);
        for (a, b) in o.offset.iter().zip([3.0, 1.0, -2.0]) {
            assert!(close(*a, b, 1e-9), "{o:?}");
        }
        assert!(close(o.mean_distance, 2f64.sqrt(), 1e-12), "{o:?}");
    }

    #[test]
    fn an_outlier_moves_the_median_less_than_the_mean() {
        // Four points at the origin and one 100 cm away: the median stays
        // at the origin (a data point), the mean would move 20 cm.
        let e = [[0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3], [100.0, 0.0, 0.0]];
        let o = constant_offset(&e);
        assert_eq!(o.offset, [0.0; 3]);
        assert_eq!(o.mean_distance, 20.0);
    }

    #[test]
    fn a_data_point_at_the_mean_is_left_when_it_is_not_the_median() {
        // The mean (0, 0, 0) is a data point, so the first step starts on
        // it; three of the other four points pull towards +x, one towards
        // -x, so the median is (1, 0, 0): mean distance (1 + 0 + 0 + 0 + 4)
        // / 5 = 1, where (0, 0, 0) leaves 1.2.
        let e = [[0.0; 3], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-3.0, 0.0, 0.0]];
        let o = constant_offset(&e);
        assert!(close(o.mean_distance, 1.0, 1e-9), "{o:?}");
        assert!(dist(o.offset, [1.0, 0.0, 0.0]) < 1e-6, "{o:?}");
        // And a data point at the mean that is the median is kept: the
        // four others' pulls cancel.
        let e = [[0.0; 3], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, -5.0, 0.0]];
        let o = constant_offset(&e);
        assert_eq!(o.offset, [0.0; 3]);
        assert_eq!(o.mean_distance, 12.0 / 5.0);
    }

    #[test]
    fn two_points_leave_half_their_distance() {
        // Any point of the segment is a median of two points.
        let e = [[1.0, 2.0, 3.0], [1.0, 2.0, -1.0]];
        let o = constant_offset(&e);
        assert!(close(o.mean_distance, 2.0, 1e-12), "{o:?}");
    }

    #[test]
    fn a_non_finite_vector_gives_a_non_finite_distance() {
        let e = [[1.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0], [0.0, 2.0, 0.0]];
        assert!(!constant_offset(&e).mean_distance.is_finite());
        let e = [[1.0, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0]];
        assert!(!constant_offset(&e).mean_distance.is_finite());
    }

    #[test]
    fn the_same_vectors_give_the_same_bits() {
        let e: Vec<[f64; 3]> =
            (0..500).map(|i| [(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos(), 0.01 * i as f64]).collect();
        let (a, b) = (constant_offset(&e), constant_offset(&e));
        assert_eq!(a.offset.map(f64::to_bits), b.offset.map(f64::to_bits));
        assert_eq!(a.mean_distance.to_bits(), b.mean_distance.to_bits());
    }

    /// No step along an axis or a diagonal, of any of several sizes, lowers
    /// the mean distance below `o`'s by more than rounding.
    fn is_a_minimum(e: &[[f64; 3]], o: Offset) -> Result<(), String> {
        let slack = 1e-9 * (1.0 + o.mean_distance);
        for h in [1e-6, 1e-3, 1e-2, 0.1, 1.0] {
            for dir in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, -0.48, 0.64]] {
                for sign in [-1.0, 1.0] {
                    let c = [0, 1, 2].map(|k| o.offset[k] + sign * h * dir[k]);
                    let m = mean_distance(e, c);
                    if m + slack < o.mean_distance {
                        return Err(format!("step {h} along {dir:?}: {m} below {}", o.mean_distance));
                    }
                }
            }
        }
        Ok(())
    }

    #[test]
    fn a_median_beside_a_repeated_point_is_reached() {
        // Four of the nine vectors are one point, whose pull nearly holds
        // the median on it: it lies just beside, where the steps crawl (500
        // of them stopped 1.4e-8 of the mean distance short, which a step
        // of 1e-3 along the diagonal found; proptest's case).
        let p = [-1.2084117084384927, 2.296690302478295, -3.774817267117607];
        let e = [
            p,
            [4.832454143362677, -0.25404664732676124, -2.725300328736573],
            [2.6304621136487003, -3.66854259327534, -4.809086427857834],
            [-2.274915069508525, -0.749252983878169, 4.289924246757768],
            [-1.2487246651801607, -1.0168927365662608, 2.814293131023224],
            [2.959534725492644, -2.642122844612615, 0.0],
            p,
            p,
            p,
        ];
        let o = constant_offset(&e);
        is_a_minimum(&e, o).unwrap();
        assert!(close(o.mean_distance, mean_distance(&e, o.offset), 0.0), "{o:?}");
    }

    fn vectors() -> impl Strategy<Value = Vec<[f64; 3]>> {
        // Clusters around a random centre, plus some repeated points (the
        // median may sit on one).
        (
            prop::array::uniform3(-20.0f64..20.0),
            prop::collection::vec(prop::array::uniform3(-5.0f64..5.0), 1..60),
            0usize..4,
        )
            .prop_map(|(centre, d, repeats)| {
                let mut v: Vec<[f64; 3]> =
                    d.iter().map(|x| [centre[0] + x[0], centre[1] + x[1], centre[2] + x[2]]).collect();
                for _ in 0..repeats {
                    v.push(v[0]);
                }
                v
            })
    }

    proptest! {
        /// The offset is a minimum: no step along an axis or a diagonal,
        /// of any of several sizes, lowers the mean distance, and it is
        /// never above that at zero (the APE) or at the mean.
        #[test]
        fn the_offset_minimises_the_mean_distance(e in vectors()) {
            let o = constant_offset(&e);
            prop_assert!(close(o.mean_distance, mean_distance(&e, o.offset), 0.0));
            let slack = 1e-9 * (1.0 + o.mean_distance);
            prop_assert!(o.mean_distance <= mean_distance(&e, [0.0; 3]));
            let n = e.len() as f64;
            let mean = [0, 1, 2].map(|k| e.iter().map(|x| x[k]).sum::<f64>() / n);
            prop_assert!(o.mean_distance <= mean_distance(&e, mean) + slack);
            prop_assert!(is_a_minimum(&e, o).is_ok(), "{}", is_a_minimum(&e, o).unwrap_err());
        }
    }
}
