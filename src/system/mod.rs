//! What each system is, as data: coordinates, state and control layouts,
//! image format, objects and their colour channels, the data distribution
//! and its rejection rules, read from the system's folder (`file.rs`). Code
//! elsewhere reads these tables instead of matching on the system by name.
pub mod file;

use crate::error::{Error, Result};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{OnceLock, RwLock};

/// Length of one frame in seconds (docs/paper.md).
pub const DT: f64 = 0.05;

/// Time of frame `i` in seconds; divides by the frame rate so that printed
/// times read 0.15, not 0.15000000000000002.
pub fn frame_time(i: usize) -> f64 {
    i as f64 / (1.0 / DT).round()
}

/// A system: a handle into this process's table of systems, which holds
/// the paper's three (built in) and every folder loaded since
/// ([`SystemKind::load`], or a path or `systems/` name given where a system
/// is asked for).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SystemKind(u16);

// The paper's systems keep the names they had as enum variants.
#[allow(non_upper_case_globals)]
impl SystemKind {
    /// A uniform rod on a pivot, one torque.
    pub const Pendulum: SystemKind = SystemKind(0);
    /// A cart on a rail with a pole, force on the cart and torque at the hinge.
    pub const Cartpole: SystemKind = SystemKind(1);
    /// Two links, torques at both joints.
    pub const Acrobot: SystemKind = SystemKind(2);
}

/// One system of the table.
struct Entry {
    spec: &'static SystemSpec,
    /// The folder it was loaded from (None: built in).
    dir: Option<PathBuf>,
    /// How files name it: its name, or the path it was loaded by when that
    /// folder is not `systems/<name>`.
    source: String,
}

/// The table of systems, the paper's three first: from their folders
/// `systems/<name>/`, embedded so the binary runs from anywhere
/// (docs/systems.md).
fn table() -> &'static RwLock<Vec<Entry>> {
    static TABLE: OnceLock<RwLock<Vec<Entry>>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let paper = [
            (
                SystemKind::Pendulum,
                "pendulum",
                include_str!("../../systems/pendulum/system.yaml"),
                include_str!("../../systems/pendulum/model.xml"),
            ),
            (
                SystemKind::Cartpole,
                "cartpole",
                include_str!("../../systems/cartpole/system.yaml"),
                include_str!("../../systems/cartpole/model.xml"),
            ),
            (
                SystemKind::Acrobot,
                "acrobot",
                include_str!("../../systems/acrobot/system.yaml"),
                include_str!("../../systems/acrobot/model.xml"),
            ),
        ];
        let entries = paper
            .into_iter()
            .map(|(kind, name, yaml, mjcf)| {
                let path = Path::new("systems").join(name).join("system.yaml");
                let spec = file::parse(&path, yaml, name, kind, mjcf)
                    .unwrap_or_else(|e| panic!("the built-in {name} system: {e}"));
                Entry {
                    spec: Box::leak(Box::new(spec)),
                    dir: None,
                    source: name.to_string(),
                }
            })
            .collect();
        RwLock::new(entries)
    })
}

/// How a generalised coordinate lives: on the circle or on the line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CoordKind {
    /// An angle in radians (S^1).
    Angle,
    /// A translation in metres (R).
    Position,
}

/// One generalised coordinate.
#[derive(Debug, Clone, Copy)]
pub struct Coordinate {
    /// Name used in JSON and plots (e.g. `phi`).
    pub name: &'static str,
    /// Circle or line.
    pub kind: CoordKind,
}

/// One rigid object of the picture: drawn in its own colour channel.
#[derive(Debug, Clone, Copy)]
pub struct ObjectSpec {
    /// Name of the MJCF geom that draws it.
    pub name: &'static str,
    /// MJCF geom group holding only this object (rendered on its own).
    pub geom_group: usize,
    /// Image channel that holds the object (also the channel of its colour).
    pub channel: usize,
    /// The coordinate the object's encoder gives and its decoder draws: an
    /// angle rotates the object about its anchor, a position moves it along x.
    pub coordinate: usize,
    /// Where the object hangs: its encoder reads its channel with the anchor
    /// moved to the centre (an attention window), its decoder draws it there.
    pub anchor: Anchor,
}

/// Where an object's own frame sits in the picture, from the coordinates of
/// objects encoded before it (normalised image units: x right, y down,
/// [-1, 1] across the view).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The centre of the view (a pivot, or a cart's rail).
    Centre,
    /// On the rail at position coordinate k: (r_k, 0) (a pole on its cart).
    Track(usize),
    /// At the end of the link of angle coordinate k: a learned point of
    /// that link's content drawn with its pose (l (sin q_k, cos q_k) when the
    /// content points along +y); the object's angle is then absolute (the
    /// acrobot's second link).
    LinkEnd(usize),
}

/// Size of one frame, channel first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageSpec {
    /// Colour channels (1 grey, 3 RGB).
    pub channels: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// World size of the square view, metres.
    pub view_m: f64,
    /// Anti-aliasing: render this many times larger per side and box-filter
    /// down (1: hard-edged frames of pure 0 and 255).
    pub supersample: usize,
    /// How the frames are drawn.
    pub style: Style,
}

/// How a system's frames are drawn (`image.style`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Style {
    /// The paper's: each object alone in its own channel, a flat colour on
    /// black.
    #[default]
    Flat,
    /// One lit RGB render of the whole scene: the objects in their MJCF
    /// colours over a checkered backdrop, a key light and a dimmed
    /// headlight, objects hiding one another where they overlap.
    Shaded,
}

impl ImageSpec {
    /// Bytes in one frame.
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Whether the frame is empty (never, for the systems here).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Everything lagvae knows about one system.
#[derive(Debug)]
pub struct SystemSpec {
    /// Which system.
    pub kind: SystemKind,
    /// Lower-case name used on the command line and in files.
    pub name: &'static str,
    /// The text of the MJCF model.
    pub mjcf: &'static str,
    /// Generalised coordinates q; the state is [q, qdot].
    pub coordinates: &'static [Coordinate],
    /// Names of the control inputs.
    pub control_names: &'static [&'static str],
    /// Symmetric actuator range: |u_i| <= this (the MJCF's ctrlrange).
    pub control_limit: f64,
    /// The paper's constant controls of the data set.
    pub control_set: &'static [&'static [f64]],
    /// Frame format.
    pub image: ImageSpec,
    /// Objects, one per channel used.
    pub objects: &'static [ObjectSpec],
    /// Initial state distribution: independent uniform ranges per state entry.
    pub initial_ranges: &'static [(f64, f64)],
    /// Rejection rule: a trajectory is dropped when some frame has
    /// |state[i]| >= bound[i] (the reference's rules).
    pub state_bounds: &'static [Option<f64>],
    /// The paper's swing-up task and gains (docs/paper.md).
    pub control: ControlDefaults,
}

/// A swing-up task and the energy-shaping controller's diagonal gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlDefaults {
    /// Start state [q, qdot].
    pub start: &'static [f64],
    /// Goal configuration q.
    pub goal: &'static [f64],
    /// Proportional gains, one per coordinate.
    pub kp: &'static [f64],
    /// Derivative gains, one per coordinate.
    pub kd: &'static [f64],
}

impl SystemKind {
    /// All systems, in the paper's order.
    pub const ALL: [SystemKind; 3] = [
        SystemKind::Pendulum,
        SystemKind::Cartpole,
        SystemKind::Acrobot,
    ];

    /// The system's description.
    pub fn spec(self) -> &'static SystemSpec {
        table().read().expect("system table")[usize::from(self.0)].spec
    }

    /// Lower-case name (its folder's name).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// Whether this is one of the paper's three, which have closed-form
    /// equations of motion (`src/physics.rs`).
    pub fn is_paper(self) -> bool {
        usize::from(self.0) < SystemKind::ALL.len()
    }

    /// Loads the system in folder `dir` (its `system.yaml` and MJCF model;
    /// docs/systems.md), once per folder and process.
    pub fn load(dir: &Path) -> Result<SystemKind> {
        let what = || dir.join("system.yaml").display().to_string();
        let canon = dir
            .canonicalize()
            .map_err(|e| Error::invalid(what(), format!("cannot read it: {e}")))?;
        let name = canon
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| Error::invalid(what(), "the folder needs a name".to_string()))?
            .to_string();
        let mut t = table().write().expect("system table");
        if let Some(i) = t
            .iter()
            .position(|e| e.dir.as_deref() == Some(canon.as_path()))
        {
            return Ok(SystemKind(i as u16));
        }
        if let Some(e) = t.iter().find(|e| e.spec.name == name) {
            let from = e
                .dir
                .as_ref()
                .map_or("built in".to_string(), |d| d.display().to_string());
            return Err(Error::invalid(
                what(),
                format!("a system named '{name}' is already loaded ({from}); give the folder another name"),
            ));
        }
        let kind = SystemKind(u16::try_from(t.len()).expect("fewer than 65536 systems"));
        let spec: &'static SystemSpec = Box::leak(Box::new(file::load_dir(&canon, &name, kind)?));
        let local = Path::new("systems").join(&name).canonicalize().ok();
        let source = if local.as_deref() == Some(canon.as_path()) {
            name
        } else {
            dir.display().to_string()
        };
        t.push(Entry {
            spec,
            dir: Some(canon),
            source,
        });
        Ok(kind)
    }

    /// How files and configs name the system (see [`Entry::source`]).
    pub fn source(self) -> String {
        table().read().expect("system table")[usize::from(self.0)]
            .source
            .clone()
    }
}

impl fmt::Debug for SystemKind {
    // As the enum it was printed: `Pendulum`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = self.name();
        let mut c = name.chars();
        match c.next() {
            Some(first) => write!(f, "{}{}", first.to_uppercase(), c.as_str()),
            None => Ok(()),
        }
    }
}

impl fmt::Display for SystemKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SystemKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        // A system already in the table, by name or by the path it was
        // loaded by; then a folder at that path; then one under systems/.
        let known = {
            let t = table().read().expect("system table");
            t.iter().position(|e| e.spec.name == s || e.source == s)
        };
        if let Some(i) = known {
            return Ok(SystemKind(i as u16));
        }
        for dir in [Path::new(s).to_path_buf(), Path::new("systems").join(s)] {
            if dir.join("system.yaml").is_file() {
                return SystemKind::load(&dir);
            }
        }
        Err(Error::UnknownSystem(s.to_string()))
    }
}

// Written by name (`system: cartpole`), read through FromStr so a typo gets
// the same message as on the command line.
impl serde::Serialize for SystemKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.source())
    }
}

impl<'de> serde::Deserialize<'de> for SystemKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl SystemSpec {
    /// Number of generalised coordinates.
    pub fn nq(&self) -> usize {
        self.coordinates.len()
    }

    /// The kind of each coordinate, in order.
    pub fn kinds(&self) -> Vec<CoordKind> {
        self.coordinates.iter().map(|c| c.kind).collect()
    }

    /// The index of the coordinate called `name`.
    pub fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.coordinates.iter().position(|c| c.name == name)
    }

    /// Length of the state [q, qdot].
    pub fn state_dim(&self) -> usize {
        2 * self.nq()
    }

    /// Number of control inputs.
    pub fn control_dim(&self) -> usize {
        self.control_names.len()
    }

    /// Names of the state entries, e.g. `[phi, phidot]`.
    pub fn state_names(&self) -> Vec<String> {
        let q = self.coordinates.iter().map(|c| c.name.to_string());
        let qd = self.coordinates.iter().map(|c| format!("{}dot", c.name));
        q.chain(qd).collect()
    }

    /// SHA-256 of the embedded MJCF, hex: identifies the physics and drawing.
    pub fn mjcf_sha256(&self) -> String {
        use sha2::{Digest, Sha256};
        let digest = Sha256::digest(self.mjcf.as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Checks a full state: right length, finite entries.
    pub fn check_state(&self, what: &str, state: &[f64]) -> Result<()> {
        self.check_vector(what, state, &self.state_names())
    }

    /// Checks a control: right length, finite, inside the actuator range.
    pub fn check_control(&self, what: &str, u: &[f64]) -> Result<()> {
        let names: Vec<String> = self.control_names.iter().map(|s| s.to_string()).collect();
        self.check_vector(what, u, &names)?;
        if let Some(x) = u.iter().find(|x| x.abs() > self.control_limit) {
            return Err(Error::invalid(
                what,
                format!(
                    "{x} is outside the actuator range [-{0}, {0}]",
                    self.control_limit
                ),
            ));
        }
        Ok(())
    }

    /// Checks a configuration q: one finite value per coordinate.
    pub fn check_configuration(&self, what: &str, q: &[f64]) -> Result<()> {
        let names: Vec<String> = self
            .coordinates
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        self.check_vector(what, q, &names)
    }

    /// Checks one finite value per coordinate (gains, goals), saying what
    /// they are (`noun`) when they are not.
    pub fn check_per_coordinate(&self, what: &str, v: &[f64], noun: &str) -> Result<()> {
        let n = self.nq();
        if v.len() != n || v.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid(
                what,
                format!("{} needs {n} finite {noun}, got {v:?}", self.name),
            ));
        }
        Ok(())
    }

    /// Checks that `xs` has one finite value per name.
    fn check_vector(&self, what: &str, xs: &[f64], names: &[String]) -> Result<()> {
        if xs.len() != names.len() {
            return Err(Error::invalid(
                what,
                format!(
                    "{} expects {} values [{}], got {}",
                    self.name,
                    names.len(),
                    names.join(", "),
                    xs.len()
                ),
            ));
        }
        check_finite(what, xs)
    }

    /// Errors in the objects' layout that no model could be built from:
    /// each coordinate has exactly one object, channels exist, an anchor
    /// hangs from a coordinate of the right kind encoded earlier.
    pub fn check_objects(&self) -> std::result::Result<(), String> {
        let n = self.coordinates.len();
        let mut seen = vec![false; n];
        for (i, obj) in self.objects.iter().enumerate() {
            if obj.coordinate >= n || seen[obj.coordinate] {
                return Err(format!(
                    "object {i} ({}) has coordinate {}: each of the {n} coordinates needs exactly one object",
                    obj.name, obj.coordinate
                ));
            }
            if obj.channel >= self.image.channels {
                return Err(format!(
                    "object {} draws into channel {} of a {}-channel image",
                    obj.name, obj.channel, self.image.channels
                ));
            }
            let need = match obj.anchor {
                Anchor::Centre => None,
                Anchor::Track(k) => Some((k, CoordKind::Position)),
                Anchor::LinkEnd(k) => Some((k, CoordKind::Angle)),
            };
            if let Some((k, kind)) = need {
                if k >= n || !seen[k] || self.coordinates[k].kind != kind {
                    return Err(format!(
                        "object {} hangs from coordinate {k}, which must be a {kind:?} encoded by an earlier object",
                        obj.name
                    ));
                }
            }
            seen[obj.coordinate] = true;
        }
        if seen.iter().any(|s| !s) {
            return Err("a coordinate has no object".into());
        }
        Ok(())
    }

    /// Whether one state passes the reference's rejection rules.
    pub fn accepts_state(&self, s: &[f64]) -> bool {
        s.iter()
            .zip(self.state_bounds)
            .all(|(x, b)| x.is_finite() && b.is_none_or(|b| x.abs() < b))
    }

    /// Whether a whole trajectory passes the reference's rejection rules.
    pub fn accepts(&self, states: &[Vec<f64>]) -> bool {
        states.iter().all(|s| self.accepts_state(s))
    }
}

/// Checks that every entry of `xs` is finite, naming the first that is not.
pub(crate) fn check_finite(what: &str, xs: &[f64]) -> Result<()> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(Error::invalid(
            what,
            format!("entry {i} is {} (values must be finite)", xs[i]),
        )),
        None => Ok(()),
    }
}

/// Parses a comma-separated list of numbers, e.g. `--state 3.14,0`.
pub fn parse_vector(what: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>()
                .map_err(|_| Error::invalid(what, format!("'{s}' is not a number (in '{text}')")))
        })
        .collect()
}
