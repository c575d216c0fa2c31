//! Colours and line weights shared by the player, the GIF and the SVG strip,
//! so the three outputs look alike. Sans-serif system fonts only.

/// An sRGB colour.
pub(crate) type Rgb = [u8; 3];

/// Page background.
pub(crate) const BACKGROUND: Rgb = [255, 255, 255];
/// Text and the plot cursor.
pub(crate) const INK: Rgb = [33, 37, 41];
/// Secondary text.
pub(crate) const MUTED: Rgb = [108, 117, 125];
/// Grid and axis lines.
pub(crate) const GRID: Rgb = [222, 226, 230];
/// The avatar's forecast.
pub(crate) const AVATAR: Rgb = [232, 89, 12];
/// The interlocutor.
pub(crate) const HUMAN: Rgb = [25, 113, 194];
/// The recorded avatar (ghost).
pub(crate) const GHOST: Rgb = [134, 142, 150];
/// The `mean(delta)` series.
pub(crate) const DELTA: Rgb = [112, 72, 232];
/// Shade of the seed frames (recorded, not forecast) in the plot.
pub(crate) const SEED: Rgb = [241, 243, 245];

/// Opacity of the ghost figure.
pub(crate) const GHOST_ALPHA: f64 = 0.55;
/// Opacity of the pose of one second earlier.
pub(crate) const EARLIER_ALPHA: f64 = 0.3;
/// How much of the background a bone at the far side is mixed with.
pub(crate) const FAR_FADE: f64 = 0.45;
/// Depth (cm behind the person's root) at which a bone is fully "far".
pub(crate) const FAR_DEPTH: f64 = 35.0;

/// Colour of an event type in the plot's event rows.
pub(crate) fn event_color(kind: &str) -> Rgb {
    match kind {
        "nod" => [47, 158, 68],
        "head_emphasis" => [102, 168, 15],
        "beat" => [240, 140, 0],
        "posture_shift" => [174, 62, 201],
        "backchannel" => [12, 133, 153],
        "interruption" => [224, 49, 49],
        "exclamation" => [194, 37, 92],
        "pitch_accent" => [173, 181, 189],
        "phrase_final_accent" => [134, 142, 150],
        _ => MUTED,
    }
}

/// `#rrggbb`.
pub(crate) fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// `a` mixed with `b` by `t` (0 = `a`).
pub(crate) fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    let m = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round() as u8;
    [m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2])]
}

/// How far (0..1) to fade a bone towards the background for its depth
/// relative to the person's root (negative = behind).
pub(crate) fn far_fade(rel_depth: f64) -> f64 {
    (-rel_depth / FAR_DEPTH).clamp(0.0, 1.0) * FAR_FADE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_mix_and_fade() {
        assert_eq!(hex(AVATAR), "#e8590c");
        assert_eq!(mix([0, 0, 0], [255, 255, 255], 0.5), [128, 128, 128]);
        assert_eq!(mix(AVATAR, BACKGROUND, 0.0), AVATAR);
        assert_eq!(far_fade(10.0), 0.0);
        assert_eq!(far_fade(-1000.0), FAR_FADE);
        assert_ne!(event_color("nod"), event_color("beat"));
        assert_eq!(event_color("unknown"), MUTED);
    }
}
