//! The naive reference of the convolution, generic over f32/f64: what the
//! finite-difference properties run on and what the fast path is checked against.

use crate::dims::{ConvDims, ConvGrads, ConvParams, SeqDims};
use dram_kernels::{Real, ShapeError};

/// Validates `x[B,T,in]` and `y[B,T,out]` (named `y_arg`) and the parameters for `op`.
pub(crate) fn check_io(
    op: &'static str,
    dims: &ConvDims,
    seq: &SeqDims,
    weight: usize,
    bias: usize,
    x: usize,
    y_arg: &'static str,
    y: usize,
) -> Result<(), ShapeError> {
    dims.check_params(op, weight, bias)?;
    ShapeError::check_len(op, "x", seq.len(op, "x", dims.in_ch)?, x)?;
    ShapeError::check_len(op, y_arg, seq.len(op, y_arg, dims.out_ch)?, y)
}

/// Reference forward: `y[b,t,o] = bias[o] + sum_j sum_i W[o,i,j] x[b, t-(K-1-j)d, i]`,
/// frames before 0 being 0. Overwrites `y[B,T,out]`; `x` is `[B,T,in]`.
pub fn conv1d_forward_ref<T: Real>(
    dims: ConvDims,
    seq: SeqDims,
    params: ConvParams<'_, T>,
    x: &[T],
    y: &mut [T],
) -> Result<(), ShapeError> {
    let op = "conv1d_forward_ref";
    check_io(op, &dims, &seq, params.weight.len(), params.bias.len(), x.len(), "y", y.len())?;
    let ConvDims { in_ch, out_ch, kernel, dilation } = dims;
    for b in 0..seq.batch {
        for t in 0..seq.time {
            for o in 0..out_ch {
                let mut s = params.bias[o];
                for j in 0..kernel {
                    let shift = (kernel - 1 - j) * dilation;
                    if t < shift {
                        continue;
                    }
                    let src = (b * seq.time + t - shift) * in_ch;
                    for i in 0..in_ch {
                        s += params.weight[(o * in_ch + i) * kernel + j] * x[src + i];
                    }
                }
                y[(b * seq.time + t) * out_ch + o] = s;
            }
        }
    }
    Ok(())
}

/// Reference backward: from `dy[B,T,out]` and the forward input `x[B,T,in]`,
/// accumulates `dweight`, `dbias` and (if given) `dx[B,T,in]` with `+=`.
pub fn conv1d_backward_ref<T: Real>(
    dims: ConvDims,
    seq: SeqDims,
    params: ConvParams<'_, T>,
    x: &[T],
    dy: &[T],
    grads: ConvGrads<'_, T>,
    dx: Option<&mut [T]>,
) -> Result<(), ShapeError> {
    let op = "conv1d_backward_ref";
    check_io(op, &dims, &seq, params.weight.len(), params.bias.len(), x.len(), "dy", dy.len())?;
    dims.check_params(op, grads.dweight.len(), grads.dbias.len())?;
    if let Some(dx) = &dx {
        ShapeError::check_len(op, "dx", x.len(), dx.len())?;
    }
    let ConvDims { in_ch, out_ch, kernel, dilation } = dims;
    let mut dx = dx;
    for b in 0..seq.batch {
        for t in 0..seq.time {
            for o in 0..out_ch {
                let g = dy[(b * seq.time + t) * out_ch + o];
                #[cfg(test)]
                let skip_bias = b > 0 && crate::mutation::active(crate::mutation::Mutation::RefBiasFirstSequence);
                #[cfg(not(test))]
                let skip_bias = false;
                if !skip_bias {
                    grads.dbias[o] += g;
                }
                for j in 0..kernel {
                    let shift = (kernel - 1 - j) * dilation;
                    #[cfg(test)]
                    let shift_dx = if crate::mutation::active(crate::mutation::Mutation::RefInputShift) {
                        shift + 1
                    } else {
                        shift
                    };
                    #[cfg(not(test))]
                    let shift_dx = shift;
                    #[cfg(test)]
                    let jw = if crate::mutation::active(crate::mutation::Mutation::RefWeightTap) {
                        kernel - 1 - j
                    } else {
                        j
                    };
                    #[cfg(not(test))]
                    let jw = j;
                    if t >= shift {
                        let src = (b * seq.time + t - shift) * in_ch;
                        for i in 0..in_ch {
                            grads.dweight[(o * in_ch + i) * kernel + jw] += g * x[src + i];
                        }
                    }
                    if let Some(dx) = dx.as_deref_mut()
                        && t >= shift_dx
                    {
                        let src = (b * seq.time + t - shift_dx) * in_ch;
                        for i in 0..in_ch {
                            dx[src + i] += g * params.weight[(o * in_ch + i) * kernel + j];
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mutation::{self, Mutation};
    use dram_testing::{Rng, check_gradient};
    use proptest::prelude::*;

    /// K = 2, d = 2, one channel: y[t] = b + w0 x[t-2] + w1 x[t].
    #[test]
    fn hand_case_forward_and_backward() {
        let dims = ConvDims::new(1, 1, 2, 2).unwrap();
        let seq = SeqDims::new(1, 4);
        let w = [10.0f64, 1.0];
        let bias = [0.5f64];
        let x = [1.0, 2.0, 3.0, 4.0];
        let mut y = [0.0; 4];
        conv1d_forward_ref(dims, seq, ConvParams { weight: &w, bias: &bias }, &x, &mut y).unwrap();
        assert_eq!(y, [1.5, 2.5, 13.5, 24.5]);
        let dy = [1.0, 0.0, 0.0, 2.0];
        let (mut dw, mut db, mut dx) = ([100.0, 0.0], [0.0], [0.0; 4]);
        conv1d_backward_ref(
            dims,
            seq,
            ConvParams { weight: &w, bias: &bias },
            &x,
            &dy,
            ConvGrads { dweight: &mut dw, dbias: &mut db },
            Some(&mut dx),
        )
        .unwrap();
        // dw0 = sum_t dy[t] x[t-2] = 2*2 (accumulated onto 100); dw1 = 1*1 + 2*4.
        assert_eq!(dw, [104.0, 9.0]);
        assert_eq!(db, [3.0]);
        // dx[s] = dy[s] w1 + dy[s+2] w0.
        assert_eq!(dx, [1.0, 20.0, 0.0, 2.0]);
    }

    #[test]
    fn dilation_beyond_the_sequence_only_sees_the_current_frame() {
        let dims = ConvDims::new(1, 1, 3, 50).unwrap();
        let seq = SeqDims::new(2, 3);
        let (w, bias) = ([7.0f64, 5.0, 2.0], [1.0]);
        let x = [1.0, 2.0, 3.0, -1.0, -2.0, -3.0];
        let mut y = [0.0; 6];
        conv1d_forward_ref(dims, seq, ConvParams { weight: &w, bias: &bias }, &x, &mut y).unwrap();
        assert_eq!(y, [3.0, 5.0, 7.0, -1.0, -3.0, -5.0]);
    }

    #[test]
    fn empty_batches_and_sequences_are_valid() {
        let dims = ConvDims::new(2, 3, 2, 1).unwrap();
        let p = ConvParams { weight: &[0.0f64; 12], bias: &[0.0; 3] };
        for seq in [SeqDims::new(0, 5), SeqDims::new(3, 0)] {
            conv1d_forward_ref(dims, seq, p, &[], &mut []).unwrap();
        }
        let err = conv1d_forward_ref(dims, SeqDims::new(1, 2), p, &[0.0; 3], &mut [0.0; 6]).unwrap_err();
        assert_eq!(err, ShapeError::Len { op: "conv1d_forward_ref", arg: "x", expected: 4, got: 3 });
    }

    /// A random case: dims, sequence shape, parameters, input and the weights
    /// `w` of the scalar `L = <w, y>` (so `dy = w`).
    #[derive(Debug, Clone)]
    pub(crate) struct Case {
        pub dims: ConvDims,
        pub seq: SeqDims,
        pub weight: Vec<f64>,
        pub bias: Vec<f64>,
        pub x: Vec<f64>,
        pub w: Vec<f64>,
    }

    impl Case {
        pub(crate) fn random(
            rng: &mut Rng,
            in_ch: usize,
            out_ch: usize,
            kernel: usize,
            dilation: usize,
            batch: usize,
            time: usize,
        ) -> Case {
            let dims = ConvDims::new(in_ch, out_ch, kernel, dilation).unwrap();
            let seq = SeqDims::new(batch, time);
            Case {
                weight: rng.vec(dims.weight_len(), -1.0, 1.0),
                bias: rng.vec(out_ch, -1.0, 1.0),
                x: rng.vec(batch * time * in_ch, -1.0, 1.0),
                w: rng.vec(batch * time * out_ch, -1.0, 1.0),
                dims,
                seq,
            }
        }

        fn loss(&self, weight: &[f64], bias: &[f64], x: &[f64]) -> f64 {
            let mut y = vec![0.0; self.w.len()];
            conv1d_forward_ref(self.dims, self.seq, ConvParams { weight, bias }, x, &mut y).unwrap();
            dram_testing::weighted_sum(&y, &self.w)
        }

        /// Every analytic gradient against central differences.
        pub(crate) fn check(&self) -> Result<(), String> {
            let (mut dw, mut db, mut dx) =
                (vec![0.0; self.weight.len()], vec![0.0; self.bias.len()], vec![0.0; self.x.len()]);
            conv1d_backward_ref(
                self.dims,
                self.seq,
                ConvParams { weight: &self.weight, bias: &self.bias },
                &self.x,
                &self.w,
                ConvGrads { dweight: &mut dw, dbias: &mut db },
                Some(&mut dx),
            )
            .map_err(|e| e.to_string())?;
            check_gradient("dweight", |p| self.loss(p, &self.bias, &self.x), &self.weight, &dw)?;
            check_gradient("dbias", |p| self.loss(&self.weight, p, &self.x), &self.bias, &db)?;
            check_gradient("dx", |p| self.loss(&self.weight, &self.bias, p), &self.x, &dx)
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Central finite differences in f64 agree with the reference backward
        /// over channels 1..9, K 1..4, dilation 1..8, T 1..40, batch 1..3.
        #[test]
        fn reference_gradients_match_finite_differences(
            in_ch in 1usize..=9, out_ch in 1usize..=9, kernel in 1usize..=4, dilation in 1usize..=8,
            batch in 1usize..=3, time in 1usize..=40, seed in any::<u64>(),
        ) {
            let case = Case::random(&mut Rng::new(seed), in_ch, out_ch, kernel, dilation, batch, time);
            case.check().map_err(TestCaseError::fail)?;
        }
    }

    /// Each deliberate bug in the reference backward is caught by the property's check.
    #[test]
    fn gradient_check_rejects_each_reference_mutation() {
        let case = Case::random(&mut Rng::new(42), 3, 2, 3, 2, 2, 12);
        assert!(case.check().is_ok());
        for (m, tensor) in [
            (Mutation::RefWeightTap, "dweight"),
            (Mutation::RefBiasFirstSequence, "dbias"),
            (Mutation::RefInputShift, "dx"),
        ] {
            let r = mutation::with(m, || case.check());
            let err = r.expect_err(&format!("{m:?} was not caught"));
            assert!(err.starts_with(tensor), "{m:?}: {err}");
        }
    }
}
