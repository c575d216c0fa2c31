//! The fixed camera shared by the player, the GIF and the SVG strip.
//!
//! World frame: the avatar stands on the left (negative X), the interlocutor
//! on the right, each turned from the camera towards the other by
//! [`Camera::face_deg`] (0 = both face the camera, 90 = pure profile), so
//! they face each other in a three-quarter view. Y is up; the camera looks
//! down the -Z axis from `dist` cm away, raised by `elev_deg`, with a mild
//! perspective. The player's JavaScript implements the same projection
//! (`project` in `player.js`) from the numbers of [`Camera`] and
//! [`Placement`]; the player can orbit the azimuth, the GIF and SVG use the
//! default.

/// Camera parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Camera {
    /// How far each person is turned from the camera towards the other (degrees).
    pub(crate) face_deg: f64,
    /// Camera elevation above the horizontal (degrees; positive looks down).
    pub(crate) elev_deg: f64,
    /// Camera azimuth about the vertical axis (degrees).
    pub(crate) azim_deg: f64,
    /// Distance of the camera from the world origin (cm).
    pub(crate) dist: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera { face_deg: 55.0, elev_deg: 10.0, azim_deg: 0.0, dist: 520.0 }
    }
}

/// Where a person stands: X position in the world and yaw (radians; the
/// person's +Z axis goes to `(sin yaw, 0, cos yaw)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Placement {
    pub(crate) x: f64,
    pub(crate) yaw: f64,
}

impl Placement {
    /// The left person (`side = -1`, facing right) or the right one (`+1`),
    /// `half_gap` cm from the middle.
    pub(crate) fn new(side: f64, half_gap: f64, cam: &Camera) -> Placement {
        Placement { x: side * half_gap, yaw: -side * cam.face_deg.to_radians() }
    }

    /// A point of the person's frame in the world.
    pub(crate) fn world(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        [c * p[0] + s * p[2] + self.x, p[1], -s * p[0] + c * p[2]]
    }
}

/// A projected point: screen X (right), screen Y (up), both in cm at the
/// world origin's depth, and the depth towards the camera (cm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Projected {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) depth: f64,
}

impl Camera {
    /// Projects a world point.
    pub(crate) fn project(&self, w: [f64; 3]) -> Projected {
        let (sa, ca) = self.azim_deg.to_radians().sin_cos();
        let x = ca * w[0] + sa * w[2];
        let z = -sa * w[0] + ca * w[2];
        let (se, ce) = self.elev_deg.to_radians().sin_cos();
        let y = w[1] * ce - z * se;
        let depth = z * ce + w[1] * se;
        let k = self.dist / (self.dist - depth).max(1e-3 * self.dist);
        Projected { x: x * k, y: y * k, depth }
    }
}

/// A screen rectangle in projected cm: `[x_min, x_max, y_min, y_max]`.
pub(crate) type ViewBox = [f64; 4];

/// The part of the projected plane that the figures use: per frame the
/// extent of all points, then the 0.5 % and 99.5 % quantiles of the per-frame
/// minima and maxima (so a few wild frames of a bad forecast do not shrink
/// the figures), padded by 6 %.
pub(crate) fn fit_box(frame_extents: &[ViewBox]) -> ViewBox {
    if frame_extents.is_empty() {
        return [-100.0, 100.0, -50.0, 100.0];
    }
    let q = |k: usize, lower: bool| -> f64 {
        let mut v: Vec<f64> = frame_extents.iter().map(|e| e[k]).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len() - 1;
        let i = if lower { n * 5 / 1000 } else { n - n * 5 / 1000 };
        v[i]
    };
    let (x0, x1, y0, y1) = (q(0, true), q(1, false), q(2, true), q(3, false));
    let (w, h) = ((x1 - x0).max(1.0), (y1 - y0).max(1.0));
    [x0 - 0.06 * w, x1 + 0.06 * w, y0 - 0.06 * h, y1 + 0.06 * h]
}

/// The map from projected cm to pixels that fits `bx` into the pixel
/// rectangle `(left, top, width, height)`, centred, keeping the aspect ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Fit {
    scale: f64,
    ox: f64,
    oy: f64,
}

impl Fit {
    pub(crate) fn new(bx: ViewBox, left: f64, top: f64, width: f64, height: f64) -> Fit {
        let (w, h) = ((bx[1] - bx[0]).max(1e-9), (bx[3] - bx[2]).max(1e-9));
        let scale = (width / w).min(height / h);
        let ox = left + 0.5 * width - scale * 0.5 * (bx[0] + bx[1]);
        let oy = top + 0.5 * height + scale * 0.5 * (bx[2] + bx[3]);
        Fit { scale, ox, oy }
    }

    /// Pixels per projected cm.
    pub(crate) fn scale(&self) -> f64 {
        self.scale
    }

    /// Pixel coordinates (x right, y down) of a projected point.
    pub(crate) fn px(&self, p: Projected) -> (f64, f64) {
        (self.ox + self.scale * p.x, self.oy - self.scale * p.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn people_face_each_other() {
        let cam = Camera::default();
        let left = Placement::new(-1.0, 60.0, &cam);
        let right = Placement::new(1.0, 60.0, &cam);
        let fwd = |pl: &Placement| {
            let a = pl.world([0.0, 0.0, 0.0]);
            let b = pl.world([0.0, 0.0, 1.0]);
            [b[0] - a[0], b[2] - a[2]]
        };
        let (fl, fr) = (fwd(&left), fwd(&right));
        assert!(fl[0] > 0.8 && fr[0] < -0.8, "the left one faces right and vice versa: {fl:?} {fr:?}");
        assert!(fl[1] > 0.5 && fr[1] > 0.5, "both turned towards the camera (+Z)");
        assert!(close(left.world([0.0; 3])[0], -60.0));
        // The left person's own left (+X) points away from the camera: the far arm.
        assert!(left.world([1.0, 0.0, 0.0])[2] < 0.0);
    }

    #[test]
    fn projection_elevation_and_perspective() {
        let cam = Camera { face_deg: 0.0, elev_deg: 0.0, azim_deg: 0.0, dist: 500.0 };
        let p = cam.project([10.0, 20.0, 0.0]);
        assert!(close(p.x, 10.0) && close(p.y, 20.0) && close(p.depth, 0.0));
        let near = cam.project([10.0, 0.0, 100.0]);
        assert!(close(near.x, 12.5), "perspective: 500 / 400: {}", near.x);
        let raised = Camera { elev_deg: 30.0, ..cam };
        // Looking down: a point nearer the camera appears lower.
        assert!(raised.project([0.0, 0.0, 50.0]).y < 0.0);
        let turned = Camera { azim_deg: 90.0, ..cam };
        assert!(close(turned.project([0.0, 0.0, 10.0]).x, 10.0 * 500.0 / 500.0));
    }

    #[test]
    fn fit_box_is_robust_and_fit_centres() {
        let mut ext: Vec<ViewBox> = (0..1000).map(|_| [-100.0, 100.0, -20.0, 80.0]).collect();
        ext[3] = [-1e6, 1e6, -1e6, 1e6];
        let b = fit_box(&ext);
        assert!(close(b[0], -112.0) && close(b[1], 112.0) && close(b[2], -26.0) && close(b[3], 86.0), "{b:?}");
        let f = Fit::new([-10.0, 10.0, 0.0, 10.0], 0.0, 0.0, 400.0, 100.0);
        assert!(close(f.scale(), 10.0));
        let (x, y) = f.px(Projected { x: 0.0, y: 5.0, depth: 0.0 });
        assert!(close(x, 200.0) && close(y, 50.0));
        assert_eq!(fit_box(&[]).len(), 4);
    }
}
