//! What each of the paper's three systems is, as data: coordinates, state and
//! control layouts, image format, objects and their colour channels, the data
//! distribution and its rejection rules. Code elsewhere reads these tables
//! instead of matching on the system by name.
use crate::error::{Error, Result};
use std::fmt;
use std::str::FromStr;

/// Length of one frame in seconds (docs/paper.md).
pub const DT: f64 = 0.05;

/// Time of frame `i` in seconds; divides by the frame rate so that printed
/// times read 0.15, not 0.15000000000000002.
pub fn frame_time(i: usize) -> f64 {
    i as f64 / (1.0 / DT).round()
}

/// The three systems of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SystemKind {
    /// A uniform rod on a pivot, one torque.
    Pendulum,
    /// A cart on a rail with a pole, force on the cart and torque at the hinge.
    Cartpole,
    /// Two links, torques at both joints.
    Acrobot,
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
    /// The MJCF model, embedded so the binary runs from anywhere.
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

const PI: f64 = std::f64::consts::PI;
/// The reference samples angles in +-3.14, not +-pi: kept as it is.
#[allow(clippy::approx_constant)]
const REF_PI: f64 = 3.14;

/// The paper's 9 constant controls of a two-input system: 0, +-1, +-2 on one
/// input at a time.
const TWO_INPUT_CONTROLS: &[&[f64]] = &[
    &[0.0, 0.0],
    &[0.0, 1.0],
    &[0.0, -1.0],
    &[0.0, 2.0],
    &[0.0, -2.0],
    &[1.0, 0.0],
    &[-1.0, 0.0],
    &[2.0, 0.0],
    &[-2.0, 0.0],
];

static PENDULUM: SystemSpec = SystemSpec {
    kind: SystemKind::Pendulum,
    name: "pendulum",
    mjcf: include_str!("../models/pendulum.xml"),
    coordinates: &[Coordinate {
        name: "phi",
        kind: CoordKind::Angle,
    }],
    control_names: &["torque"],
    control_limit: 30.0,
    control_set: &[&[0.0], &[-1.0], &[1.0], &[-2.0], &[2.0]],
    image: ImageSpec {
        channels: 1,
        height: 32,
        width: 32,
        view_m: 4.4,
        // The reference's pendulum frames are grey-level (anti-aliased), and a
        // rotated content image can match those; hard 1.45 px edges it cannot.
        supersample: 4,
    },
    objects: &[ObjectSpec {
        name: "rod",
        geom_group: 1,
        channel: 0,
        coordinate: 0,
        anchor: Anchor::Centre,
    }],
    initial_ranges: &[(-PI, PI), (-0.5, 0.5)],
    state_bounds: &[None, None],
    control: ControlDefaults {
        start: &[REF_PI, 0.0],
        goal: &[0.0],
        kp: &[6.0],
        kd: &[1.0],
    },
};

static CARTPOLE: SystemSpec = SystemSpec {
    kind: SystemKind::Cartpole,
    name: "cartpole",
    mjcf: include_str!("../models/cartpole.xml"),
    coordinates: &[
        Coordinate {
            name: "r",
            kind: CoordKind::Position,
        },
        Coordinate {
            name: "phi",
            kind: CoordKind::Angle,
        },
    ],
    control_names: &["cart_force", "hinge_input"],
    control_limit: 30.0,
    control_set: TWO_INPUT_CONTROLS,
    image: ImageSpec {
        channels: 3,
        height: 64,
        width: 64,
        view_m: 4.8,
        supersample: 1,
    },
    objects: &[
        ObjectSpec {
            name: "cart",
            geom_group: 1,
            channel: 0,
            coordinate: 0,
            anchor: Anchor::Centre,
        },
        ObjectSpec {
            name: "pole",
            geom_group: 2,
            channel: 1,
            coordinate: 1,
            anchor: Anchor::Track(0),
        },
    ],
    initial_ranges: &[(-2.2, 2.2), (-REF_PI, REF_PI), (-0.1, 0.1), (-0.2, 0.2)],
    // The reference keeps a trajectory only while the cart centre stays in view.
    state_bounds: &[Some(2.4 - 0.001), None, None, None],
    control: ControlDefaults {
        start: &[0.9, REF_PI, 0.0, 0.0],
        goal: &[0.0, 0.0],
        kp: &[5.0, 29.0],
        kd: &[1.0, 9.0],
    },
};

static ACROBOT: SystemSpec = SystemSpec {
    kind: SystemKind::Acrobot,
    name: "acrobot",
    mjcf: include_str!("../models/acrobot.xml"),
    coordinates: &[
        Coordinate {
            name: "phi1",
            kind: CoordKind::Angle,
        },
        Coordinate {
            name: "phi2",
            kind: CoordKind::Angle,
        },
    ],
    control_names: &["shoulder_torque", "elbow_torque"],
    control_limit: 30.0,
    control_set: TWO_INPUT_CONTROLS,
    image: ImageSpec {
        channels: 3,
        height: 64,
        width: 64,
        view_m: 4.4,
        supersample: 1,
    },
    objects: &[
        ObjectSpec {
            name: "link1",
            geom_group: 1,
            channel: 0,
            coordinate: 0,
            anchor: Anchor::Centre,
        },
        ObjectSpec {
            name: "link2",
            geom_group: 2,
            channel: 1,
            coordinate: 1,
            anchor: Anchor::LinkEnd(0),
        },
    ],
    initial_ranges: &[
        (-REF_PI, REF_PI),
        (-REF_PI, REF_PI),
        (-REF_PI, REF_PI),
        (-REF_PI, REF_PI),
    ],
    state_bounds: &[None, None, Some(4.0 * PI), Some(9.0 * PI)],
    control: ControlDefaults {
        start: &[0.0, 0.0, 0.0, 0.0],
        goal: &[REF_PI, 0.0],
        kp: &[35.0, 20.0],
        kd: &[25.0, 1.05],
    },
};

impl SystemKind {
    /// All systems, in the paper's order.
    pub const ALL: [SystemKind; 3] = [
        SystemKind::Pendulum,
        SystemKind::Cartpole,
        SystemKind::Acrobot,
    ];

    /// The system's description.
    pub fn spec(self) -> &'static SystemSpec {
        match self {
            SystemKind::Pendulum => &PENDULUM,
            SystemKind::Cartpole => &CARTPOLE,
            SystemKind::Acrobot => &ACROBOT,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        self.spec().name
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
        SystemKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::UnknownSystem(s.to_string()))
    }
}

// Written by name (`system: cartpole`), read through FromStr so a typo gets
// the same message as on the command line.
impl serde::Serialize for SystemKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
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

fn check_finite(what: &str, xs: &[f64]) -> Result<()> {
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
