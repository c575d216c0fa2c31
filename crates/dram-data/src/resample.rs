//! Resampling pose sequences to the model frame rate with slerp.
//!
//! A sequence of `T` frames at `fps_in` covers `T / fps_in` seconds; the
//! output has `round(T * fps_out / fps_in)` frames so that it covers the same
//! time. Output frame `k` sits at `k / fps_out` seconds and is the slerp of
//! the two input frames around it (per joint); times past the last input frame
//! hold it. When the two rates would drift apart by less than half an output
//! frame over the whole sequence (a frame time printed as `0.011111` for 90
//! fps, say), the input is copied unchanged.

use crate::error::DataError;
use crate::quat::{Quat, make_continuous};

/// Whether two frame rates are the same for resampling purposes.
pub fn same_rate(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs())
}

/// Whether `frames` frames at `fps_in` can be taken as frames at `fps_out`:
/// the two clocks drift apart by less than half an output frame.
pub fn copy_suffices(frames: usize, fps_in: f64, fps_out: f64) -> bool {
    same_rate(fps_in, fps_out) || frames as f64 * (1.0 / fps_in - 1.0 / fps_out).abs() < 0.5 / fps_out
}

/// The number of output frames for `frames` input frames.
pub fn resampled_len(frames: usize, fps_in: f64, fps_out: f64) -> usize {
    if copy_suffices(frames, fps_in, fps_out) {
        return frames;
    }
    (frames as f64 * fps_out / fps_in).round() as usize
}

/// Resamples `[T, 4J]` quaternion poses from `fps_in` to `fps_out`.
pub fn resample_poses(poses: &[f32], joints: usize, fps_in: f64, fps_out: f64) -> Result<Vec<f32>, DataError> {
    if !(fps_in.is_finite() && fps_in > 0.0 && fps_out.is_finite() && fps_out > 0.0) {
        return Err(DataError::config(format!("frame rates must be positive numbers, got {fps_in} and {fps_out}")));
    }
    let p = 4 * joints;
    if p == 0 || !poses.len().is_multiple_of(p) {
        return Err(DataError::invalid(format!(
            "pose array of {} values is not a whole number of {}-value frames",
            poses.len(),
            p
        )));
    }
    let frames = poses.len() / p;
    if copy_suffices(frames, fps_in, fps_out) || frames == 0 {
        return Ok(poses.to_vec());
    }
    let n_out = resampled_len(frames, fps_in, fps_out);
    let too_long = || {
        DataError::invalid(format!(
            "{frames} frames at {fps_in} fps resample to {n_out} frames at {fps_out} fps, more than memory holds"
        ))
    };
    let mut out = Vec::new();
    out.try_reserve_exact(n_out.checked_mul(p).ok_or_else(too_long)?).map_err(|_| too_long())?;
    let q_at = |t: usize, j: usize| {
        let o = t * p + 4 * j;
        Quat::new(poses[o] as f64, poses[o + 1] as f64, poses[o + 2] as f64, poses[o + 3] as f64)
    };
    for k in 0..n_out {
        let s = k as f64 * fps_in / fps_out; // position in input frames
        let i0 = (s.floor() as usize).min(frames - 1);
        let i1 = (i0 + 1).min(frames - 1);
        let u = if i1 == i0 { 0.0 } else { s - i0 as f64 };
        for j in 0..joints {
            let q = Quat::slerp(q_at(i0, j), q_at(i1, j), u);
            let q = q.normalized().unwrap_or(Quat::IDENTITY);
            out.extend_from_slice(&q.to_f32());
        }
    }
    make_continuous(&mut out, joints);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quat::Axis;

    fn seq(angles: &[f64]) -> Vec<f32> {
        angles.iter().flat_map(|&a| Quat::about(Axis::Y, a).to_f32()).collect()
    }

    fn angle_of(p: &[f32]) -> f64 {
        let q = Quat::from_f32(&[p[0], p[1], p[2], p[3]]);
        2.0 * q.y.atan2(q.w)
    }

    #[test]
    fn upsampling_30_to_90_interpolates_linearly_in_angle() {
        let input = seq(&[0.0, 0.3, 0.6]);
        let out = resample_poses(&input, 1, 30.0, 90.0).unwrap();
        assert_eq!(out.len() / 4, 9);
        let expected = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.6, 0.6];
        for (k, e) in expected.iter().enumerate() {
            let a = angle_of(&out[4 * k..4 * k + 4]);
            assert!((a - e).abs() < 1e-6, "frame {k}: {a} vs {e}");
        }
    }

    #[test]
    fn downsampling_keeps_duration() {
        let angles: Vec<f64> = (0..120).map(|i| i as f64 * 0.01).collect();
        let out = resample_poses(&seq(&angles), 1, 120.0, 90.0).unwrap();
        assert_eq!(out.len() / 4, 90);
        // Output frame 3 is at 3/90 s = input frame 4.
        assert!((angle_of(&out[12..16]) - 0.04).abs() < 1e-6);
    }

    #[test]
    fn equal_rates_copy_and_bad_rates_fail() {
        let input = seq(&[0.1, 0.2]);
        assert_eq!(resample_poses(&input, 1, 90.0, 90.0000001).unwrap(), input);
        assert!(resample_poses(&input, 1, 0.0, 90.0).is_err());
        assert!(resample_poses(&input[..7], 1, 30.0, 90.0).is_err());
        assert_eq!(resampled_len(300, 30.0, 90.0), 900);
        // A frame time printed as 0.011111 s is 90 fps for a 2-minute take...
        let fps = 1.0 / 0.011111;
        assert!(copy_suffices(10_800, fps, 90.0));
        assert_eq!(resampled_len(10_800, fps, 90.0), 10_800);
        // ...but over 10 hours the clocks drift by more than half a frame.
        assert!(!copy_suffices(3_240_000, fps, 90.0));
    }

    #[test]
    fn slerp_takes_the_short_way_across_sign_flips() {
        let mut input = seq(&[0.2, 0.4]);
        for v in &mut input[4..8] {
            *v = -*v;
        }
        let out = resample_poses(&input, 1, 1.0, 2.0).unwrap();
        let q = Quat::from_f32(&[out[4], out[5], out[6], out[7]]);
        assert!(q.angle_to(Quat::about(Axis::Y, 0.3)) < 1e-6);
    }
}
