//! Frames look like the paper's data: right size, flat colours on black, each
//! object in its own channel, and the pose readable from the pixels.
mod common;

use common::{axis_angle, axis_error, centroid, pixel_at};
use std::f64::consts::FRAC_PI_2;

/// "About a pixel": the rods are 1.5-3 px wide and the hard-edged ones
/// rasterise without anti-aliasing, so a row can gain a pixel and move the
/// centroid.
const TOL_PX: f64 = 1.25;
/// Axis direction error allowed for a rod 14-20 px long.
const TOL_AXIS: f64 = 0.08;
use lagvae::sim::{FrameRenderer, Simulator};
use lagvae::system::{SystemKind, SystemSpec};

fn setup(kind: SystemKind) -> (&'static SystemSpec, Simulator, FrameRenderer) {
    let spec = kind.spec();
    let sim = Simulator::new(spec).unwrap();
    let r = FrameRenderer::new(&sim).unwrap();
    (spec, sim, r)
}

fn state_of(spec: &SystemSpec, q: &[f64]) -> Vec<f64> {
    let mut s = q.to_vec();
    s.resize(spec.state_dim(), 0.0);
    s
}

#[test]
fn frames_have_the_paper_sizes_and_flat_colours() {
    // Hard-edged systems hold only 0 and 255; an anti-aliased one (drawn s
    // times larger) holds coverage levels k / s^2 and some true greys.
    let sizes = [
        (SystemKind::Pendulum, 32 * 32),
        (SystemKind::Cartpole, 3 * 64 * 64),
        (SystemKind::Acrobot, 3 * 64 * 64),
    ];
    let mut rng = common::rng(10);
    for (kind, len) in sizes {
        let (spec, mut sim, mut r) = setup(kind);
        assert_eq!(r.frame_len(), len, "{kind}");
        for _ in 0..20 {
            let mut q = common::uniform(&mut rng, spec.nq(), 3.1);
            if kind == SystemKind::Cartpole {
                q[0] *= 0.6;
            }
            let f = r.render_state(&mut sim, &state_of(spec, &q)).unwrap();
            assert_eq!(f.len(), len);
            // No lights or shading: only coverage levels of full intensity.
            let s2 = (spec.image.supersample * spec.image.supersample) as u32;
            let levels: Vec<u8> = (0..=s2).map(|k| ((k * 255 + s2 / 2) / s2) as u8).collect();
            assert!(
                f.iter().all(|v| levels.contains(v)),
                "{kind} at {q:?}: a value off the {} coverage levels",
                s2 + 1
            );
            assert!(f.contains(&255), "{kind} at {q:?}: nothing fully lit");
            if spec.image.supersample > 1 {
                assert!(
                    f.iter().any(|&v| v > 0 && v < 255),
                    "{kind} at {q:?}: no anti-aliased edge"
                );
            }
            if spec.image.channels == 3 {
                assert!(
                    f[2 * 64 * 64..].iter().all(|&v| v == 0),
                    "{kind}: blue channel lit"
                );
            }
        }
    }
}

#[test]
fn pendulum_pose_is_recovered_from_pixel_moments() {
    let (spec, mut sim, mut r) = setup(SystemKind::Pendulum);
    let px = spec.image.view_m / spec.image.width as f64;
    for i in 0..60 {
        let phi = -3.1 + 6.2 * i as f64 / 59.0;
        let f = r.render_state(&mut sim, &[phi, 0.0]).unwrap();
        let (x, z, n) = centroid(&f, spec.image, 0).unwrap();
        // The rod's midpoint, 0.5 m from the pivot; positive phi tips it left.
        let (ex, ez) = (-0.5 * phi.sin(), 0.5 * phi.cos());
        let err = ((x - ex).powi(2) + (z - ez).powi(2)).sqrt();
        assert!(
            err < TOL_PX * px,
            "phi {phi}: centroid ({x:.3},{z:.3}) vs ({ex:.3},{ez:.3}), {:.2} px",
            err / px
        );
        // The rod points from the pivot at angle pi/2 + phi from +x.
        let axis = axis_angle(&f, spec.image, 0);
        // 8 px long at 32 x 32: coarser than the 64 px systems.
        assert!(
            axis_error(axis, FRAC_PI_2 + phi) < 0.15,
            "phi {phi}: axis {axis:.3}"
        );
        // A 1.2 m x 0.2 m capsule is 0.23 m^2, about 12 px; rasterisation of a
        // 1.45 px wide rod varies with the angle.
        assert!((6..=22).contains(&n), "phi {phi}: rod covers {n} px");
    }
}

#[test]
fn cartpole_pose_is_recovered_from_pixel_moments() {
    let (spec, mut sim, mut r) = setup(SystemKind::Cartpole);
    let img = spec.image;
    let px = img.view_m / img.width as f64;
    let mut rng = common::rng(11);
    for _ in 0..60 {
        let q = [
            common::uniform(&mut rng, 1, 0.9)[0],
            common::uniform(&mut rng, 1, 3.1)[0],
        ];
        let f = r.render_state(&mut sim, &state_of(spec, &q)).unwrap();
        let (cx, cz, cn) = centroid(&f, img, 0).unwrap();
        assert!(
            (cx - q[0]).abs() < TOL_PX * px && cz.abs() < TOL_PX * px,
            "cart at {q:?}: ({cx:.3},{cz:.3})"
        );
        // About 9 x 6 px.
        assert!((45..=72).contains(&cn), "cart covers {cn} px");
        let (px_, pz, _) = centroid(&f, img, 1).unwrap();
        // Pole midpoint 0.7 m from the pivot; positive phi tips toward +r.
        let (ex, ez) = (q[0] + 0.7 * q[1].sin(), 0.7 * q[1].cos());
        let err = ((px_ - ex).powi(2) + (pz - ez).powi(2)).sqrt();
        assert!(
            err < TOL_PX * px,
            "pole at {q:?}: ({px_:.3},{pz:.3}) vs ({ex:.3},{ez:.3})"
        );
        let axis = axis_angle(&f, img, 1);
        assert!(
            axis_error(axis, FRAC_PI_2 - q[1]) < TOL_AXIS,
            "pole at {q:?}: axis {axis:.3}"
        );
    }
}

#[test]
fn acrobot_pose_is_recovered_from_pixel_moments() {
    let (spec, mut sim, mut r) = setup(SystemKind::Acrobot);
    let img = spec.image;
    let px = img.view_m / img.width as f64;
    let mut rng = common::rng(12);
    for _ in 0..60 {
        let q = common::uniform(&mut rng, 2, 3.1);
        let f = r.render_state(&mut sim, &state_of(spec, &q)).unwrap();
        let (x1, z1, _) = centroid(&f, img, 0).unwrap();
        let (x2, z2, _) = centroid(&f, img, 1).unwrap();
        // phi1 = 0 hangs down, angles counter-clockwise, phi2 relative to link 1.
        let (e1x, e1z) = (0.5 * q[0].sin(), -0.5 * q[0].cos());
        let a = q[0] + q[1];
        let (e2x, e2z) = (q[0].sin() + 0.5 * a.sin(), -q[0].cos() - 0.5 * a.cos());
        let d1 = ((x1 - e1x).powi(2) + (z1 - e1z).powi(2)).sqrt();
        let d2 = ((x2 - e2x).powi(2) + (z2 - e2z).powi(2)).sqrt();
        assert!(
            d1 < TOL_PX * px && d2 < TOL_PX * px,
            "acrobot at {q:?}: errors {:.2} / {:.2} px",
            d1 / px,
            d2 / px
        );
        // Link directions: -pi/2 (down) turned counter-clockwise by the angles.
        let (a1, a2) = (axis_angle(&f, img, 0), axis_angle(&f, img, 1));
        assert!(
            axis_error(a1, q[0] - FRAC_PI_2) < TOL_AXIS,
            "link 1 at {q:?}: axis {a1:.3}"
        );
        assert!(
            axis_error(a2, a - FRAC_PI_2) < TOL_AXIS,
            "link 2 at {q:?}: axis {a2:.3}"
        );
    }
}

#[test]
fn channels_are_separate_and_overlaps_light_both() {
    // Cartpole: the cart's channel ignores the pole angle; the pole's channel
    // ignores nothing but never holds the cart.
    let (spec, mut sim, mut r) = setup(SystemKind::Cartpole);
    let plane = 64 * 64;
    let a = r
        .render_state(&mut sim, &state_of(spec, &[0.5, 0.3]))
        .unwrap();
    let b = r
        .render_state(&mut sim, &state_of(spec, &[0.5, -2.0]))
        .unwrap();
    assert_eq!(a[..plane], b[..plane], "cart channel depends on the pole");
    assert_ne!(a[plane..2 * plane], b[plane..2 * plane]);
    // The foot of the pole sits inside the cart: both channels lit there.
    let (fx, fz) = (0.5 + 0.15 * 0.3f64.sin(), 0.15 * 0.3f64.cos());
    assert_eq!(pixel_at(&a, spec.image, 0, fx, fz), 255);
    assert_eq!(pixel_at(&a, spec.image, 1, fx, fz), 255);

    let (spec, mut sim, mut r) = setup(SystemKind::Acrobot);
    let q = [0.7, -1.2];
    let a = r.render_state(&mut sim, &state_of(spec, &q)).unwrap();
    let b = r
        .render_state(&mut sim, &state_of(spec, &[0.7, 2.0]))
        .unwrap();
    assert_eq!(a[..plane], b[..plane], "link 1 channel depends on phi2");
    // Link 2 folded back onto link 1: both fully visible, lit together.
    let folded = r
        .render_state(&mut sim, &state_of(spec, &[0.7, std::f64::consts::PI]))
        .unwrap();
    let (mx, mz) = (0.5 * 0.7f64.sin(), -0.5 * 0.7f64.cos());
    assert_eq!(pixel_at(&folded, spec.image, 0, mx, mz), 255);
    assert_eq!(pixel_at(&folded, spec.image, 1, mx, mz), 255);
    let n1 = folded[..plane].iter().filter(|&&v| v > 0).count();
    let n2 = folded[plane..2 * plane].iter().filter(|&&v| v > 0).count();
    let m1 = a[..plane].iter().filter(|&&v| v > 0).count();
    assert!(
        n1 == m1 && n2 > m1 / 2,
        "folded acrobot: link 1 {n1} px (alone {m1}), link 2 {n2} px"
    );
}

#[test]
fn one_renderer_draws_many_frames_and_is_deterministic() {
    let (spec, mut sim, mut r) = setup(SystemKind::Acrobot);
    let s = state_of(spec, &[1.0, 0.5]);
    let first = r.render_state(&mut sim, &s).unwrap();
    for i in 0..50 {
        r.render_state(&mut sim, &state_of(spec, &[i as f64 * 0.1, 0.0]))
            .unwrap();
    }
    assert_eq!(first, r.render_state(&mut sim, &s).unwrap());
    let mut short = vec![0u8; 10];
    assert!(r.render_into(&mut sim, &mut short).is_err());
}

#[test]
fn the_one_pass_render_equals_drawing_each_object_alone() {
    let mut rng = common::rng(13);
    for kind in SystemKind::ALL {
        let (spec, mut sim, mut r) = setup(kind);
        let mut alone = vec![0u8; r.frame_len()];
        for i in 0..400 {
            let mut q = common::uniform(&mut rng, spec.nq(), 3.2);
            if kind == SystemKind::Cartpole {
                q[0] *= 0.8;
            }
            if i % 10 == 0 && spec.nq() == 2 && kind == SystemKind::Acrobot {
                q[1] = std::f64::consts::PI; // folded: link 2 on top of link 1
            }
            let fast = r.render_state(&mut sim, &state_of(spec, &q)).unwrap();
            r.render_each_alone_into(&mut sim, &mut alone).unwrap();
            assert!(
                fast == alone,
                "{kind} at {q:?}: one-pass render differs from per-object renders"
            );
        }
    }
}
