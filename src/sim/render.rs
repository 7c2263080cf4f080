//! Off-screen flat-colour renders through EGL, in the paper's image format.
//!
//! Each object lands in its own channel and, where objects overlap, both
//! channels are lit, as in the reference's additive drawing. A plain MuJoCo
//! render would hide one object behind the other; drawing each object alone
//! (its geom group) avoids that at twice the cost. The fast path draws all in
//! one pass with the later objects half transparent and nearer the camera, and
//! thresholds each channel; the tests check it equals drawing them alone.
//!
//! Systems whose frames are anti-aliased (the pendulum, as in the reference's
//! grey-level frames) are drawn `supersample` times larger, thresholded there,
//! and box-filtered down: a pixel's value is the share of it the object covers.
//! Thresholding before filtering keeps the one-pass trick exact.
//!
//! A system with `image.style: shaded` is drawn otherwise: one lit RGB
//! render of the whole scene, every geom group shown, box-filtered down,
//! over the backdrop and lights [`shaded_mjcf`] adds to its MJCF.
use crate::error::{Error, Result};
use crate::sim::Simulator;
use crate::system::{ImageSpec, Style, SystemSpec};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;

/// A renderer for one system, created once per worker thread and reused.
pub struct FrameRenderer {
    spec: &'static SystemSpec,
    renderer: MjRenderer,
}

impl FrameRenderer {
    /// Creates the EGL context and MuJoCo scene for `sim`'s model.
    pub fn new(sim: &Simulator) -> Result<Self> {
        let spec = sim.spec();
        let model = sim.model();
        let cam = model
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, "front")
            .ok_or_else(|| Error::Render(format!("{} model has no camera 'front'", spec.name)))?;
        // MuJoCo draws into an off-screen buffer of the MJCF's size and
        // would silently keep only a corner of a larger frame.
        let global = &model.ffi().vis.global;
        let (w, h) = (
            spec.image.width * spec.image.supersample,
            spec.image.height * spec.image.supersample,
        );
        if (global.offwidth as usize) < w || (global.offheight as usize) < h {
            return Err(Error::Render(format!(
                "{}: frames are drawn at {w} x {h} (image size x supersample), but the MJCF's <visual><global offwidth offheight> is {} x {}",
                spec.name, global.offwidth, global.offheight
            )));
        }
        let renderer = MjRenderer::builder()
            .width(w as u32)
            .height(h as u32)
            .rgb(true)
            .depth(false)
            .camera(MjvCamera::new_fixed(cam))
            .build(model)
            .map_err(|e| Error::Render(explain_gl_error(&e.to_string())))?;
        Ok(Self { spec, renderer })
    }

    /// Bytes of one frame (channels x height x width).
    pub fn frame_len(&self) -> usize {
        self.spec.image.len()
    }

    /// Draws the simulator's current configuration into `out`, channel first
    /// (C x H x W, rows top-down), every byte written.
    pub fn render_into(&mut self, sim: &mut Simulator, out: &mut [u8]) -> Result<()> {
        self.check_len(out)?;
        let img = self.spec.image;
        let plane = img.height * img.width;
        if img.style == Style::Shaded {
            self.draw(sim, Drawn::Everything)?;
            for ch in 0..3 {
                average_into(self.rgb()?, img, ch, &mut out[ch * plane..(ch + 1) * plane]);
            }
            return Ok(());
        }
        self.draw(sim, Drawn::Objects)?;
        for obj in self.spec.objects {
            let dst = &mut out[obj.channel * plane..(obj.channel + 1) * plane];
            coverage_into(self.rgb()?, img, obj.channel.min(2), dst);
        }
        for ch in 0..img.channels {
            if !self.spec.objects.iter().any(|o| o.channel == ch) {
                out[ch * plane..(ch + 1) * plane].fill(0);
            }
        }
        Ok(())
    }

    /// The slow reference path: draws each object alone (only its geom group
    /// shown) and copies its channel. Same output as [`Self::render_into`].
    /// Shaded frames are one render of the whole scene either way.
    pub fn render_each_alone_into(&mut self, sim: &mut Simulator, out: &mut [u8]) -> Result<()> {
        if self.spec.image.style == Style::Shaded {
            return self.render_into(sim, out);
        }
        self.check_len(out)?;
        let plane = self.spec.image.height * self.spec.image.width;
        out.fill(0);
        for obj in self.spec.objects {
            self.draw(sim, Drawn::Group(obj.geom_group))?;
            let dst = &mut out[obj.channel * plane..(obj.channel + 1) * plane];
            coverage_into(self.rgb()?, self.spec.image, obj.channel.min(2), dst);
        }
        Ok(())
    }

    /// Draws the scene with the geom groups `what` names shown.
    fn draw(&mut self, sim: &mut Simulator, what: Drawn) -> Result<()> {
        let groups = &mut self.renderer.opts_mut().geomgroup;
        groups.fill(0);
        match what {
            Drawn::Group(g) => groups[g] = 1,
            Drawn::Objects => self
                .spec
                .objects
                .iter()
                .for_each(|o| groups[o.geom_group] = 1),
            Drawn::Everything => groups.fill(1),
        }
        self.renderer
            .sync_data(sim.data_mut())
            .map_err(|e| Error::Render(e.to_string()))?;
        self.renderer
            .render()
            .map_err(|e| Error::Render(e.to_string()))
    }

    fn rgb(&self) -> Result<&[u8]> {
        self.renderer
            .rgb_flat()
            .ok_or_else(|| Error::Render("RGB output is disabled".into()))
    }

    fn check_len(&self, out: &[u8]) -> Result<()> {
        if out.len() != self.spec.image.len() {
            return Err(Error::Render(format!(
                "frame buffer holds {} bytes, a {} frame needs {}",
                out.len(),
                self.spec.name,
                self.spec.image.len()
            )));
        }
        Ok(())
    }

    /// Renders `state` (velocities ignored) into a new frame.
    pub fn render_state(&mut self, sim: &mut Simulator, state: &[f64]) -> Result<Vec<u8>> {
        let zero = vec![0.0; self.spec.control_dim()];
        sim.set(state, &zero)?;
        let mut out = vec![0; self.frame_len()];
        self.render_into(sim, &mut out)?;
        Ok(out)
    }
}

/// Which geom groups a render shows.
#[derive(Clone, Copy)]
enum Drawn {
    /// One object's group.
    Group(usize),
    /// Every object's group (the flat one-pass render).
    Objects,
    /// All groups, the backdrop's included (shaded frames).
    Everything,
}

/// Writes channel `ch` of a shaded frame: each output pixel the mean of its
/// `supersample`^2 render pixels.
fn average_into(rgb: &[u8], img: ImageSpec, ch: usize, dst: &mut [u8]) {
    box_filter_into(rgb, img, dst, |px| px[ch] as u32);
}

/// The MJCF of a shaded system: its own, with a scene added around it: a
/// checkered backdrop plane behind the objects (no contacts, no mass, so the
/// dynamics are unchanged), a key light from the upper left, and a
/// headlight dimmed so that surfaces show their shading instead of one
/// flat colour. Fails, naming the element, where the file has no
/// `<worldbody>` or `</mujoco>` to put them in.
pub fn shaded_mjcf(name: &str, mjcf: &str) -> Result<String> {
    let missing = |what: &str| {
        Error::Mujoco(format!(
            "{name}: shaded frames add a backdrop and lights to the model, but its MJCF has no {what}"
        ))
    };
    let body = mjcf
        .find("<worldbody")
        .and_then(|i| mjcf[i..].find('>').map(|j| i + j + 1))
        .filter(|&i| !mjcf[..i].ends_with("/>"))
        .ok_or_else(|| missing("<worldbody> element"))?;
    let end = mjcf
        .rfind("</mujoco>")
        .ok_or_else(|| missing("</mujoco> end tag"))?;
    let scene = r#"
    <light name="lagvae_key" directional="true" pos="-3 -4 4" dir="3 4 -4" diffuse="0.55 0.55 0.55" specular="0.3 0.3 0.3"/>
    <geom name="lagvae_backdrop" type="plane" size="20 20 0.1" pos="0 3 0" zaxis="0 -1 0" material="lagvae_backdrop" contype="0" conaffinity="0" group="5"/>"#;
    let assets = r#"  <asset>
    <texture name="lagvae_backdrop" type="2d" builtin="checker" rgb1="0.42 0.40 0.36" rgb2="0.26 0.28 0.32" width="64" height="64"/>
    <material name="lagvae_backdrop" texture="lagvae_backdrop" texrepeat="8 8" texuniform="true" specular="0"/>
  </asset>
  <visual>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0.1 0.1 0.1"/>
  </visual>
"#;
    let mut out = String::with_capacity(mjcf.len() + scene.len() + assets.len());
    out.push_str(&mjcf[..body]);
    out.push_str(scene);
    out.push_str(&mjcf[body..end]);
    out.push_str(assets);
    out.push_str(&mjcf[end..]);
    Ok(out)
}

/// Writes one channel of the frame: for each output pixel, the share of its
/// `supersample`^2 render pixels where `rgb_channel` is lit, as 0..=255.
/// Renders have no anti-aliasing, so "value > 0" is exactly "object present",
/// whether it was drawn opaque or blended.
fn coverage_into(rgb: &[u8], img: ImageSpec, rgb_channel: usize, dst: &mut [u8]) {
    box_filter_into(
        rgb,
        img,
        dst,
        |px| if px[rgb_channel] > 0 { 255 } else { 0 },
    );
}

/// Each output pixel of `dst` the rounded mean of `value` over its
/// `supersample`^2 render pixels (RGB triples of `rgb`).
fn box_filter_into(rgb: &[u8], img: ImageSpec, dst: &mut [u8], value: impl Fn(&[u8]) -> u32) {
    let s = img.supersample;
    let row_px = img.width * s;
    let full = (s * s) as u32;
    for (y, dst_row) in dst.chunks_exact_mut(img.width).enumerate() {
        for (x, d) in dst_row.iter_mut().enumerate() {
            let mut sum = 0u32;
            for sy in 0..s {
                let start = ((y * s + sy) * row_px + x * s) * 3;
                sum += rgb[start..start + 3 * s]
                    .chunks_exact(3)
                    .map(&value)
                    .sum::<u32>();
            }
            *d = ((sum + full / 2) / full) as u8;
        }
    }
}

/// Turns the two EGL failures of a bare machine into the package to install.
fn explain_gl_error(msg: &str) -> String {
    if msg.contains("Enumerating devices is not supported") {
        format!(
            "{msg}: the Mesa EGL driver is missing (install libegl-mesa0, or run scripts/setup.sh)"
        )
    } else if msg.contains("swrast") || msg.contains("InitializationFailed") {
        format!("{msg}: Mesa's software rasteriser is missing (install libgl1-mesa-dri, or run scripts/setup.sh)")
    } else {
        format!("cannot create the off-screen EGL renderer: {msg}")
    }
}
