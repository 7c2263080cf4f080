//! A thin, safe layer over mujoco-rs for one system: set a state, hold a
//! constant control, advance whole 0.05 s frames.
use crate::error::{Error, Result};
use crate::system::{Style, SystemSpec, DT};
use mujoco_rs::prelude::*;

/// One system's MuJoCo model and data.
pub struct Simulator {
    spec: &'static SystemSpec,
    data: MjData<Box<MjModel>>,
    substeps: usize,
}

/// Each object's geom is in the MJCF, in the geom group the description
/// gives it, and (flat frames) lit in its channel's colour: otherwise the
/// renderer would silently draw nothing for it.
fn check_object_geoms(spec: &SystemSpec, model: &MjModel) -> Result<()> {
    for (k, obj) in spec.objects.iter().enumerate() {
        let bad = |key: &str, why: String| {
            Error::Mujoco(format!("{}: objects[{k}].{key}: {why}", spec.name))
        };
        let id = model
            .name_to_id(MjtObjBase::mjOBJ_GEOM, obj.name)
            .ok_or_else(|| {
                bad(
                    "geom",
                    format!("the MJCF has no <geom name=\"{}\">", obj.name),
                )
            })?;
        let group = model.geom_group()[id];
        if group as usize != obj.geom_group {
            return Err(bad(
                "group",
                format!(
                    "{}, but <geom name=\"{}\"> is in group {group}",
                    obj.geom_group, obj.name
                ),
            ));
        }
        let colour = obj.channel.min(2);
        if spec.image.style == Style::Flat
            && model.geom_matid()[id] < 0
            && model.geom_rgba()[id][colour] <= 0.0
        {
            return Err(bad(
                "channel",
                format!(
                    "{}, but <geom name=\"{}\"> has rgba {:?}, no {} in it: a flat frame reads each object from its channel's colour",
                    obj.channel,
                    obj.name,
                    model.geom_rgba()[id],
                    ["red", "green", "blue"][colour]
                ),
            ));
        }
    }
    Ok(())
}

impl Simulator {
    /// Loads the system's MJCF and checks that it matches the system table.
    pub fn new(spec: &'static SystemSpec) -> Result<Self> {
        let shaded;
        let xml = match spec.image.style {
            Style::Flat => spec.mjcf,
            Style::Shaded => {
                shaded = super::render::shaded_mjcf(spec.name, spec.mjcf)?;
                shaded.as_str()
            }
        };
        let model = MjModel::from_xml_string(xml)
            .map_err(|e| Error::Mujoco(format!("cannot load the {} model: {e}", spec.name)))?;
        let ffi = model.ffi();
        let (nq, nv, nu) = (ffi.nq as usize, ffi.nv as usize, ffi.nu as usize);
        if nq != spec.nq() || nv != spec.nq() || nu != spec.control_dim() {
            return Err(Error::Mujoco(format!(
                "{}: the MJCF has nq={nq} nv={nv} (its joints' degrees of freedom) and nu={nu} (its <actuator>s); its description has {} coordinates and {} controls",
                spec.name,
                spec.nq(),
                spec.control_dim()
            )));
        }
        check_object_geoms(spec, &model)?;
        let timestep = ffi.opt.timestep;
        let ratio = DT / timestep;
        let substeps = ratio.round() as usize;
        if substeps == 0 || (ratio - substeps as f64).abs() > 1e-9 {
            return Err(Error::Mujoco(format!(
                "{}: the MJCF's <option timestep=\"{timestep}\"> does not divide the frame length {DT} s",
                spec.name
            )));
        }
        let data = MjData::new(Box::new(model));
        Ok(Self {
            spec,
            data,
            substeps,
        })
    }

    /// The system simulated.
    pub fn spec(&self) -> &'static SystemSpec {
        self.spec
    }

    /// MuJoCo steps per frame.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data (for the renderer).
    pub fn data_mut(&mut self) -> &mut MjData<Box<MjModel>> {
        &mut self.data
    }

    /// Sets the state [q, qdot] and the control, and recomputes everything
    /// that depends on them (positions for drawing, accelerations).
    pub fn set(&mut self, state: &[f64], u: &[f64]) -> Result<()> {
        self.spec.check_state("state", state)?;
        self.spec.check_control("control", u)?;
        let n = self.spec.nq();
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(&state[..n]);
        self.data.qvel_mut().copy_from_slice(&state[n..]);
        self.data.ctrl_mut().copy_from_slice(u);
        self.data.forward();
        Ok(())
    }

    /// The current state [q, qdot].
    pub fn state(&self) -> Vec<f64> {
        let mut s = self.data.qpos().to_vec();
        s.extend_from_slice(self.data.qvel());
        s
    }

    /// qddot at the current state and control (after [`Simulator::set`]).
    pub fn acceleration(&self) -> Vec<f64> {
        self.data.qacc().to_vec()
    }

    /// Advances one frame of [`DT`] seconds with the control held.
    pub fn step_frame(&mut self) -> Result<()> {
        for _ in 0..self.substeps {
            self.data.step();
        }
        if self.state().iter().any(|x| !x.is_finite()) {
            return Err(Error::Mujoco(format!(
                "{} state became non-finite at t = {:.3} s",
                self.spec.name,
                self.data.time()
            )));
        }
        Ok(())
    }

    /// `frames` states starting at `state` (included), one per [`DT`], under a
    /// constant control.
    pub fn rollout(&mut self, state: &[f64], u: &[f64], frames: usize) -> Result<Vec<Vec<f64>>> {
        let all = self.rollout_while(state, u, frames, |_| true)?;
        Ok(all.expect("a rollout that keeps every state is never cut short"))
    }

    /// Like [`Simulator::rollout`], but stops and returns `None` as soon as
    /// `keep` refuses a state (rejection sampling needs no more frames).
    pub fn rollout_while(
        &mut self,
        state: &[f64],
        u: &[f64],
        frames: usize,
        keep: impl Fn(&[f64]) -> bool,
    ) -> Result<Option<Vec<Vec<f64>>>> {
        self.set(state, u)?;
        let mut out = Vec::with_capacity(frames);
        for i in 0..frames {
            if i > 0 {
                self.step_frame()?;
            }
            let s = self.state();
            if !keep(&s) {
                return Ok(None);
            }
            out.push(s);
        }
        Ok(Some(out))
    }
}
